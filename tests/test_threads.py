"""single_blas_thread: one BLAS thread while it holds, the original pools restored after, nested
and concurrent uses sharing one limit; segment_robot runs under it."""

import threading

import numpy as np
from threadpoolctl import threadpool_info, threadpool_limits

from continuumkit.threads import single_blas_thread


def _blas_threads() -> list[int]:
    import scipy.linalg  # noqa: F401  (SciPy's BLAS loaded, so it is listed)

    return [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]


def test_one_thread_inside_the_original_pools_after():
    with threadpool_limits(limits=2, user_api="blas"):  # a known starting point
        before = _blas_threads()
        assert before and all(n == 2 for n in before)
        with single_blas_thread():
            assert all(n == 1 for n in _blas_threads())
            with single_blas_thread():  # nested: still one, and the outer limit survives it
                assert all(n == 1 for n in _blas_threads())
            assert all(n == 1 for n in _blas_threads())
        assert _blas_threads() == before


def test_concurrent_uses_share_one_limit_lifted_by_the_last():
    with threadpool_limits(limits=2, user_api="blas"):
        before = _blas_threads()
        entered, release = threading.Barrier(3), threading.Event()
        seen = []

        def worker():
            with single_blas_thread():
                entered.wait()
                release.wait()
                seen.append(_blas_threads())

        threads = [threading.Thread(target=worker) for _ in range(2)]
        for t in threads:
            t.start()
        entered.wait()
        assert all(n == 1 for n in _blas_threads())
        release.set()
        for t in threads:
            t.join()
        assert all(all(n == 1 for n in s) for s in seen)
        # the two left in either order; the first to leave did not lift the other's limit, and
        # the last restored the pools as they were before the first entered
        assert _blas_threads() == before


def test_segment_robot_runs_with_one_blas_thread():
    from continuumkit.sim import scenes
    from continuumkit.vision import ColorRangeBackground, segment_robot

    ds = scenes.make_dataset("orthogonal", n_images=1, seed=0, image_size=(160, 120))
    frame = ds.frames[0]
    inside = []

    class Recording(ColorRangeBackground):
        def mask(self, image):
            inside.append(_blas_threads())
            return super().mask(image)

    with threadpool_limits(limits=2, user_api="blas"):
        before = _blas_threads()
        res = segment_robot(frame.image, frame.prior, ds.camera, background=Recording())
        assert inside and all(n == 1 for n in inside[0])
        assert _blas_threads() == before
    assert res.mask.shape == (120, 160)
    assert np.isfinite(res.energy).all()
