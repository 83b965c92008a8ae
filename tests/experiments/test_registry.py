import math

import numpy as np
import pytest

import continuumkit as ck
from continuumkit.experiments import Result
from continuumkit.experiments.registry import register


def test_registry_lists_the_fixture():
    assert "cc-fixture" in ck.experiments.names()
    assert ck.experiments.describe("cc-fixture")
    assert ck.experiments.select("cc-*") == ["cc-fixture"]
    assert ck.experiments.select("nothing-*") == []


def test_unknown_names_and_bad_seeds_are_rejected():
    with pytest.raises(ValueError, match="unknown experiment"):
        ck.experiments.run("no-such-experiment")
    with pytest.raises(ValueError, match="seed"):
        ck.experiments.run("cc-fixture", seed=-1)
    with pytest.raises(TypeError, match="name"):
        ck.experiments.run(3)


def test_registering_a_name_twice_or_outside_the_catalog_fails():
    import continuumkit.experiments.cc_fixture  # noqa: F401  (registers cc-fixture)

    with pytest.raises(ValueError, match="twice"):
        register("cc-fixture")(lambda quick, seed, progress: None)
    with pytest.raises(ValueError, match="catalog"):
        register("not-in-the-catalog")


def test_every_catalog_entry_is_registered_by_its_module():
    import importlib

    from continuumkit.experiments import CATALOG, registry

    for entry in CATALOG.values():
        module = importlib.import_module(f"continuumkit.experiments.{entry.module}")
        fn = registry._REGISTRY[entry.name].fn
        assert fn.__module__ == module.__name__
        assert registry._REGISTRY[entry.name].description == entry.description
    assert set(registry._REGISTRY) == set(CATALOG)


def test_quick_fixture_run_matches_the_spec_and_the_references():
    calls = []
    result = ck.experiments.run(
        "cc-fixture", quick=True, seed=3, progress=lambda *a: calls.append(a)
    )
    assert isinstance(result, Result)
    assert result.seed == 3 and result.quick and result.wall_time_s > 0
    rows = {r.key: r for r in result.comparison()}
    matched = [r for r in rows.values() if r.published is not None]
    assert len(matched) == 6 and all(r.passed for r in matched)
    assert result.metrics["tip_pose_error_vs_expm_max"] < 1e-12
    assert result.metrics["cable_length_error_vs_polyline_max_m"] < 1e-10
    assert result.metrics["rod_tip_error_vs_closed_form_max"] < 1e-12
    assert result.figures["arcs"][:8] == b"\x89PNG\r\n\x1a\n"
    assert calls and calls[-1][0] == calls[-1][1]


def _result(**kw):
    base = dict(name="x", description="d", metrics={"err_mm": 1.0, "iou": 0.8, "tip_m": 0.1})
    base.update(kw)
    return Result(**base)


def test_comparison_rules():
    r = _result(
        published={"err_mm": 0.95, "iou": 0.9, "tip_m": 0.1},
        higher_is_better={"iou"},
        matched={"tip_m"},
        tolerances={"iou": 0.05, "tip_m": 1e-9},
    )
    rows = {row.key: row for row in r.comparison()}
    assert rows["err_mm"].passed  # 1.0 <= 0.95 * 1.1
    assert rows["err_mm"].ratio == pytest.approx(1.0 / 0.95)
    assert not rows["iou"].passed  # 0.8 < 0.9 * 0.95
    assert rows["tip_m"].passed
    r2 = _result(published={"err_mm": 0.5})
    assert not r2.comparison()[0].passed
    r3 = _result(metrics={"err_mm": math.nan}, published={"err_mm": 1.0})
    assert r3.comparison()[0].passed is False
    assert _result().comparison()[0].passed is None


def test_published_keys_need_a_metric():
    with pytest.raises(ValueError, match="published"):
        _result(published={"missing": 1.0})


def test_figures_must_be_png_bytes_or_figures():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    r = _result(figures={"line": fig})
    assert r.figures["line"].startswith(b"\x89PNG")
    with pytest.raises(TypeError, match="figures"):
        _result(figures={"bad": "not a figure"})


def test_quick_ctr_shapes_run():
    result = ck.experiments.run("ctr-shapes", quick=True)
    rows = {r.key: r for r in result.comparison()}
    assert rows["home_tip_y_m"].passed and rows["home_tip_z_m"].passed
    assert result.metrics["home_tip_error_m"] < 1e-7
    assert result.metrics["converged_fraction"] == 1.0
    assert result.metrics["tip_change_when_steps_double_max_m"] < 1e-6
    assert result.figures["centerlines"].startswith(b"\x89PNG")
    assert len(result.tables["configurations"]) == 4


def test_quick_growing_spiral_run():
    result = ck.experiments.run("growing-spiral", quick=True)
    m = result.metrics
    assert all(math.isfinite(v) for v in m.values())
    # the corrections must beat the uncorrected initial Jacobian on the same path
    assert m["corrected_total_error_mean_mm"] < m["uncorrected_total_error_mean_mm"]
    assert 0.0 < m["final_sigma"] < 1.0  # the gain grows as the body lengthens
    assert {"spiral", "sigma_vs_length"} <= set(result.figures)
    assert len(result.tables["errors"]) == 5
    # with noisy feedback the rotation + magnitude correction stays on the path, Broyden's
    # rank-one update fits the noise and leaves it (tens of mm at its worst)
    assert m["noisy_corrected_total_error_mean_mm"] < m["noisy_broyden_total_error_mean_mm"]
    assert m["noisy_corrected_total_error_max_mm"] < 0.5 * m["noisy_broyden_total_error_max_mm"]
    # noise-free, Broyden's secant is exact to first order (the reason the noisy rerun exists)
    assert m["broyden_total_error_mean_mm"] < m["corrected_total_error_mean_mm"]


def test_run_path_noise_needs_a_generator():
    from continuumkit.sim import GrowingWorld
    from continuumkit.sim.growing_loops import BIAS_PRESSURE, run_path

    q0 = np.array([BIAS_PRESSURE] * 3 + [0.15])
    with pytest.raises(ValueError, match="rng"):
        run_path(GrowingWorld(), "corrected", np.zeros((3, 3)), q0, noise=(1e-4, 1e-3))
