"""Start-up and steady-state latency, as a new user meets them: every figure is a fresh Python
process, first with an empty compilation cache (a new temporary folder), then with the cache
that run left behind.

- ``continuumkit --help`` (baseline: importing what the CLI imported before it was made lazy:
  every subpackage and experiment module);
- import + first CTR solve of the reference robot, default backend (numba kernels; with an
  empty cache the first solve runs interpreted while they compile) against the JAX backend
  (XLA programs, from the same empty or filled cache);
- the README's Python examples (full run only: minutes with a cold cache);
- an OGPoE stream of 60 batches with sizes drawn from 1..128 (21-D simulated-arm inputs,
  M = 50) after ``continuumkit warmup``'s OGPoE task in the same process: the 99th percentile
  and the largest batch latency over the median, batches 6-60.
"""

from __future__ import annotations

import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from continuumkit.bench import BenchResult, register

_EAGER_IMPORTS = (
    "import continuumkit.control, continuumkit.dynamics, continuumkit.geometry, "
    "continuumkit.kinematics, continuumkit.learning, continuumkit.localization, "
    "continuumkit.sim, continuumkit.vision, typer, rich\n"
    "from continuumkit.experiments import catalog\n"
    "import importlib\n"
    "for e in catalog.CATALOG.values():\n"
    "    importlib.import_module('continuumkit.experiments.' + e.module)\n"
)

_CTR_FIRST_SOLVE = (
    "import continuumkit as ck\n"
    "r = ck.kinematics.ConcentricTubeRobot.reference({backend})\n"
    "assert r.solve([-0.12, -0.10, -0.08], [0.3, -0.5, 1.0]).converged\n"
)
# what a process whose background compilation finished leaves in the cache
_CTR_FILL = "from continuumkit.kinematics.ctr_solvers import KERNELS\nKERNELS.wait()\n"

_OGPOE_STREAM = """
import json, time
import numpy as np
import continuumkit as ck
from continuumkit import warmup
from continuumkit.sim.arm import sarcos_like_stream
warmup.run("lib:ogpoe")  # every padded batch size once, in this process
data = sarcos_like_stream(8000, 10, seed=0)
y, _ = data.target(1)
X = (data.X_train - data.X_train.mean(0)) / data.X_train.std(0)
y = (y - y.mean()) / y.std()
rng = np.random.default_rng(0)
sizes = rng.integers(1, 129, size=60)
model = ck.learning.OGPoE(num_inducing=50, seed=0)
model.partial_fit(X[:128], y[:128])
pos, times = 128, []
for n in sizes:
    t0 = time.perf_counter()
    model.partial_fit(X[pos : pos + n], y[pos : pos + n])
    times.append(time.perf_counter() - t0)
    pos += n
print(json.dumps({"times": times, "experts": model.n_experts}))
"""


def _run(code: str, cache: str | Path) -> float:
    """Wall time of a fresh interpreter running code [s]."""
    env = dict(os.environ, CONTINUUMKIT_CACHE_DIR=str(cache))
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True)
    return time.perf_counter() - t0


def _cold_and_warm(code: str, repeats: int, fill: str | None = None) -> tuple[float, float]:
    """Medians over repeats of (empty cache, the cache the empty-cache run filled, and ``fill``
    after it, untimed, where given)."""
    cold, warm = [], []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as folder:
            cold.append(_run(code, folder))
            if fill is not None:
                _run(fill, folder)
            warm.append(_run(code, folder))
    return statistics.median(cold), statistics.median(warm)


def _readme_code() -> str | None:
    readme = Path(__file__).resolve().parents[3] / "README.md"  # a checkout, not a wheel
    if not readme.exists():
        return None
    return "\n".join(re.findall(r"```python\n(.*?)```", readme.read_text(), flags=re.S))


@register("startup")
def bench(quick: bool) -> list[BenchResult]:
    repeats = 1 if quick else 3
    out = []
    help_code = "from continuumkit.cli import main; main(['--help'])"
    with tempfile.TemporaryDirectory() as folder:
        t_help = statistics.median(_run(help_code, folder) for _ in range(3 * repeats))
        t_eager = statistics.median(_run(_EAGER_IMPORTS, folder) for _ in range(3 * repeats))
    out.append(
        BenchResult(
            "CLI --help, fresh process",
            t_help,
            "s",
            target=1.0,
            higher_is_better=False,
            baseline="eager imports",
            baseline_value=t_eager,
            repeats=3 * repeats,
        )
    )
    default = _CTR_FIRST_SOLVE.format(backend="")
    cold, warm = _cold_and_warm(default, repeats, fill=_CTR_FILL)
    jax_cold, jax_warm = _cold_and_warm(_CTR_FIRST_SOLVE.format(backend="backend='jax'"), repeats)
    notes = {
        "cold": "the first solve interpreted while the numba kernels compile in the background",
        "warm": "the numba kernels loaded from the cache (filled by a process that waited for "
        "the compilation, untimed)",
    }
    for label, value, target, base in (
        ("cold", cold, 5.0, jax_cold),
        ("warm", warm, 1.5, jax_warm),
    ):
        out.append(
            BenchResult(
                f"import + first CTR solve, {label} cache",
                value,
                "s",
                target=target,
                higher_is_better=False,
                baseline=f"JAX backend, {label} cache",
                baseline_value=base,
                repeats=repeats,
                notes=notes[label],
            )
        )
    tour = None if quick else _readme_code()
    if tour is not None:
        cold, warm = _cold_and_warm(tour, 1)
        for label, value, target in (("cold", cold, 90.0), ("warm", warm, 30.0)):
            out.append(
                BenchResult(
                    f"README examples, {label} cache",
                    value,
                    "s",
                    target=target,
                    higher_is_better=False,
                    repeats=1,
                )
            )
    with tempfile.TemporaryDirectory() as folder:
        env = dict(os.environ, CONTINUUMKIT_CACHE_DIR=folder)
        proc = subprocess.run(
            [sys.executable, "-c", _OGPOE_STREAM], env=env, check=True, capture_output=True
        )
    stream = json.loads(proc.stdout.decode().strip().splitlines()[-1])
    times = stream["times"][5:]
    median = statistics.median(times)
    p99 = statistics.quantiles(times, n=100)[98]
    note = f"median {median:.3f} s, {stream['experts']} experts at the end"
    out.append(
        BenchResult(
            "OGPoE stream, batch sizes 1..128: p99 / median latency",
            p99 / median,
            "x",
            target=3.0,
            higher_is_better=False,
            repeats=len(times),
            notes=note,
        )
    )
    out.append(
        BenchResult(
            "OGPoE stream, batch sizes 1..128: max / median latency",
            max(times) / median,
            "x",
            target=5.0,
            higher_is_better=False,
            repeats=len(times),
            notes=note,
        )
    )
    return out
