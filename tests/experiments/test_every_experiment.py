"""Every experiment runs in CI at least once (quick). The ones no other test runs are run here,
each with its claims checked on the run's own metrics (marked slow: `pytest -m slow`)."""

import math
from pathlib import Path

import pytest

import continuumkit as ck
from continuumkit.experiments.catalog import CATALOG
from continuumkit.experiments.claims import check_claims

# experiment -> the claims (by their text's start) that a quick run must uphold: the effect the
# experiment exists to show. (Claims a quick run does not uphold are in the report's summary.)
ESSENTIAL = {
    "cable-disturbance": ["compensation reduces the payload error"],
    "cable-step": ["the dynamic model follows"],
    "growing-reach-channel": ["reaching in the channel: the corrected Jacobian beats the unc"],
    "ogpoe-ctr-free": ["deterministic twin: the learned", "deterministic twin: the hybrid"],
}
# the others are run quick by the tests of their own modules
ELSEWHERE = {
    "cc-fixture": "tests/test_report.py",
    "ctr-shapes": "tests/experiments/test_registry.py",
    "growing-spiral": "tests/experiments/test_registry.py",
    "growing-reach-free": "tests/experiments/test_growing_reach.py",
    "ogpoe-sinc": "tests/experiments/test_ogpoe_experiments.py",
    "ogpoe-sarcos": "tests/experiments/test_ogpoe_experiments.py",
    "ogpoe-ctr-obstacle": "tests/experiments/test_ogpoe_ctr.py",
    "ogpoe-trajectories": "tests/experiments/test_ogpoe_trajectories.py",
    "segmentation-ctr": "tests/experiments/test_segmentation_experiment.py",
}


def test_every_catalog_experiment_is_run_by_some_test():
    assert set(CATALOG) == set(ESSENTIAL) | set(ELSEWHERE)
    for name, path in ELSEWHERE.items():
        text = (Path(__file__).parents[2] / path).read_text()
        assert f'"{name}"' in text, f"{path} does not run {name}"


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(ESSENTIAL))
def test_quick_run_shows_its_effect(name):
    result = ck.experiments.run(name, quick=True, seed=0)
    assert result.name == name and result.metrics
    assert all(math.isfinite(v) for v in result.metrics.values()), result.metrics
    checks = check_claims(name, result.metrics)
    assert checks and all(c.held is not None for c in checks), "a claim went unmeasured"
    for start in ESSENTIAL[name]:
        (check,) = [c for c in checks if c.text.startswith(start)]
        assert check.held, f"{name}: {check.text} ({check.evidence})"
    assert result.comparison()  # measured values next to published ones
