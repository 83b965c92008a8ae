"""Reproduction on a real Dask cluster (worker processes): the same results as a serial run,
to the bit, and no experiment lost when a worker dies mid-run."""

import os
import signal
import threading
import time

import pytest

distributed = pytest.importorskip("distributed")

from continuumkit.cli import _run_many  # noqa: E402
from continuumkit.experiments.store import RunStore  # noqa: E402

TASKS = [("ogpoe-sinc", 0), ("ogpoe-sinc", 1), ("cable-step", 0)]


def _serial(tmp_path):
    return _run_many(TASKS, True, 1, None, str(tmp_path / "serial-logs"))


@pytest.mark.slow
def test_cluster_results_equal_the_serial_run_and_survive_a_killed_worker(tmp_path):
    serial = _serial(tmp_path)
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        out = {}
        store = RunStore(tmp_path / "report")
        run = threading.Thread(
            target=lambda: out.update(
                _run_many(TASKS, True, 1, cluster.scheduler_address, str(tmp_path / "logs"), store)
            )
        )
        run.start()
        # kill the process of a worker while it runs an experiment; its nanny restarts it and
        # the scheduler gives the lost task to a worker again
        victim = None
        deadline = time.monotonic() + 120
        while victim is None and time.monotonic() < deadline:
            busy = [w for w, keys in client.processing().items() if keys]
            if busy:
                victim = busy[0]
            time.sleep(0.2)
        assert victim is not None, "no task started on the cluster"
        time.sleep(1.0)  # mid-run: the experiment has begun
        pid = client.run(os.getpid, workers=[victim])[victim]
        os.kill(pid, signal.SIGKILL)
        run.join(timeout=600)
        assert not run.is_alive()

    assert set(out) == set(TASKS)
    for key in TASKS:
        assert out[key].metrics == serial[key].metrics, key  # to the bit
        stored = store.load(*key, quick=True)
        assert stored is not None and stored.metrics == serial[key].metrics
