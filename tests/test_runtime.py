"""Start-up behaviour: lazy imports, float64, the persistent compilation cache, compile counts."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from continuumkit import runtime

SRC = Path(__file__).resolve().parents[1] / "src" / "continuumkit"


def _python(code: str, **env) -> dict:
    """Run code in a fresh interpreter; it prints one JSON line, returned parsed."""
    full_env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_", "CONTINUUMKIT_"))}
    full_env.update(env)
    out = subprocess.run(
        [sys.executable, "-c", code], env=full_env, capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


_HEAVY = "['jax', 'matplotlib', 'scipy', 'sklearn']"


def test_import_help_version_and_list_load_no_jax():
    loaded = _python(
        "import io, json, sys, contextlib\n"
        "import continuumkit, continuumkit.experiments\n"
        "from continuumkit.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()) as buf:\n"
        "    codes = [main(['--help']), main(['--version']), main(['list'])]\n"
        "assert codes == [0, 0, 0], codes\n"
        "assert 'cc-fixture' in buf.getvalue() and continuumkit.__version__ in buf.getvalue()\n"
        f"print(json.dumps(sorted(m for m in {_HEAVY} if m in sys.modules)))\n"
    )
    assert loaded == []


def test_subpackages_load_on_first_use_with_float64():
    got = _python(
        "import json, sys, continuumkit as ck\n"
        "before = 'jax' in sys.modules\n"
        "x = ck.geometry.so3_exp([0.1, 0.2, 0.3])\n"
        "import jax.numpy as jnp\n"
        "print(json.dumps([before, str(jnp.zeros(1).dtype), 'continuumkit.sim' in sys.modules]))\n",
        CONTINUUMKIT_CACHE_DIR="off",
    )
    assert got == [False, "float64", False]


def test_every_jax_module_is_behind_the_runtime_settings():
    """A module that imports JAX must import continuumkit.runtime or sit in a package whose
    __init__ does, so float64 and the cache hold however the user imports it."""
    covered = {
        p.parent for p in SRC.rglob("__init__.py") if "continuumkit.runtime" in p.read_text()
    }
    offenders = []
    for path in SRC.rglob("*.py"):
        text = path.read_text()
        uses_jax = any(line.startswith(("import jax", "from jax")) for line in text.splitlines())
        if path.name == "runtime.py" or not uses_jax:
            continue
        if "continuumkit.runtime" not in text and path.parent not in covered:
            offenders.append(str(path.relative_to(SRC)))
    assert offenders == []


def test_cache_folder_from_the_environment(tmp_path):
    assert runtime.requested_dir({}) == runtime.default_cache_dir()
    assert runtime.requested_dir({"CONTINUUMKIT_CACHE_DIR": str(tmp_path)}) == tmp_path
    for off in ("off", "OFF", "0", "false", "none", ""):
        assert runtime.requested_dir({"CONTINUUMKIT_CACHE_DIR": off}) is None
    assert runtime.requested_dir({"XDG_CACHE_HOME": "/x"}) == runtime.default_cache_dir()
    if sys.platform.startswith("linux"):
        assert runtime.default_cache_dir().parts[-2:] == ("continuumkit", "jax")


_CACHE_PROBE = (
    "import json, continuumkit as ck\n"
    "from continuumkit.runtime import CompileCounter\n"
    "seg = ck.kinematics.ConstantCurvatureSegment(length=0.2, cable_radius=0.01, n_cables=3)\n"
    "with CompileCounter() as c:\n"
    "    seg.tip_pose([3.0, 4.0])\n"
    "d = ck.runtime.cache_dir()\n"
    "print(json.dumps([None if d is None else str(d), c.cache_hits, c.programs, "
    "c.backend_compiles]))\n"
)


def test_the_cache_is_written_then_read_by_a_second_process(tmp_path):
    env = {
        "CONTINUUMKIT_CACHE_DIR": str(tmp_path),
        "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
    }
    folder, hits, programs, compiled = _python(_CACHE_PROBE, **env)
    assert folder == str(tmp_path) and hits == 0 and programs >= 1 and compiled == programs
    assert any(tmp_path.iterdir())
    folder, hits, programs2, compiled = _python(_CACHE_PROBE, **env)
    assert hits == programs2 >= 1 and compiled == 0  # every program came from disk


def test_the_cache_can_be_turned_off_and_a_users_jax_cache_is_kept(tmp_path):
    folder, hits, _, _ = _python(_CACHE_PROBE, CONTINUUMKIT_CACHE_DIR="off")
    assert folder is None and hits == 0
    theirs = tmp_path / "theirs"
    folder, _, _, _ = _python(
        _CACHE_PROBE,
        CONTINUUMKIT_CACHE_DIR=str(tmp_path / "ours"),
        JAX_COMPILATION_CACHE_DIR=str(theirs),
    )
    assert folder == str(theirs) and not (tmp_path / "ours").exists()


def test_compile_counter_counts_new_programs_only():
    import jax
    import jax.numpy as jnp

    f = jax.jit(lambda x: jnp.sin(x) * 2.0)
    three, four = np.ones(3), np.ones(4)  # NumPy inputs: making them compiles nothing
    with runtime.CompileCounter() as first:
        f(three)
    with runtime.CompileCounter() as again:
        f(three)
        f(2.0 * three)
    with runtime.CompileCounter() as new_shape:
        f(four)
    assert first.programs == 1 and again.programs == 0 and new_shape.programs == 1


def test_an_unusable_kernel_cache_folder_turns_the_kernel_cache_off(tmp_path):
    """A cache folder that cannot be made (here: below a file) gives no numba cache, not an
    error; the CTR solve still answers."""
    blocker = tmp_path / "file"
    blocker.write_text("")
    code = (
        "from continuumkit import native\n"
        "import continuumkit as ck\n"
        "r = ck.kinematics.ConcentricTubeRobot.reference()\n"
        "print(native.CACHE_FOLDER, r.solve([-0.12, -0.10, -0.08], [0.0] * 3).converged)\n"
    )
    env = {"CONTINUUMKIT_CACHE_DIR": str(blocker / "cache"), "PATH": ""}
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["None", "True"]


def test_the_slp_vectorizer_is_on_only_inside_its_block():
    """numba leaves LLVM's SLP vectorizer off by default; ``native.slp_vectorizer`` turns it
    on for the kernels compiled in its block (the CTR batch's warm-up) and restores the
    setting, also when the block raises."""
    import numba

    from continuumkit import native

    before = numba.config.SLP_VECTORIZE
    with native.slp_vectorizer():
        assert numba.config.SLP_VECTORIZE == 1
    assert numba.config.SLP_VECTORIZE == before
    with pytest.raises(RuntimeError), native.slp_vectorizer():
        raise RuntimeError("a failed compile")
    assert numba.config.SLP_VECTORIZE == before


def test_a_kernel_modules_cache_version_follows_the_modules_it_calls(tmp_path, monkeypatch):
    """numba's cache checks a function's own file only: a kernel module that calls another's
    kernels is versioned (its readiness marker, its cache subfolder) by both sources."""
    import importlib

    from continuumkit import native

    (tmp_path / "ck_kernels_dep.py").write_text("X = 1\n")
    (tmp_path / "ck_kernels_top.py").write_text("Y = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    importlib.invalidate_caches()
    both = ("ck_kernels_top", "ck_kernels_dep")
    before = native._sources_digest(both)
    top_only = native._sources_digest(both[:1])
    (tmp_path / "ck_kernels_dep.py").write_text("X = 2\n")
    assert native._sources_digest(both) != before
    assert native._sources_digest(both[:1]) == top_only


def test_a_dependent_kernel_module_is_versioned_under_a_users_numba_cache_dir(
    tmp_path, monkeypatch
):
    """With NUMBA_CACHE_DIR set by the user, a kernel module that calls another's kernels
    still caches in a subfolder named by both sources (else a change of the other module would
    load stale machine code); a module without dependencies uses the user's folder as is."""
    import importlib

    import numba

    from continuumkit import native

    if native.CACHE_FOLDER is None:
        pytest.skip("kernel caching is off in this process")
    (tmp_path / "ck_kernels_dep2.py").write_text("X = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    importlib.invalidate_caches()
    user = tmp_path / "user-cache"
    monkeypatch.setattr(numba.config, "CACHE_DIR", str(user))

    def add_one(x):
        return x + 1

    dependent = native.jit_for("ck_top2", ("ck_kernels_dep2",))(add_one)
    plain = native.jit_for("ck_top2")(add_one)
    assert numba.config.CACHE_DIR == str(user)  # restored after decorating
    sub = user / f"ck_top2.{native._sources_digest(('ck_kernels_dep2',))}"
    assert Path(dependent._cache._cache_path).is_relative_to(sub)
    assert Path(plain._cache._cache_path).is_relative_to(user)
    assert not Path(plain._cache._cache_path).is_relative_to(sub)
    assert dependent(1) == 2
