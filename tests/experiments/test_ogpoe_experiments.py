"""The OGPoE experiments in quick mode: tables, figures, and no faked SARCOS numbers."""

import numpy as np
import pytest

import continuumkit as ck


@pytest.fixture(autouse=True)
def _no_sarcos(tmp_path, monkeypatch):
    monkeypatch.setenv("CONTINUUMKIT_DATA", str(tmp_path))  # SARCOS is never on the CI machine


def test_quick_sinc():
    r = ck.experiments.run("ogpoe-sinc", quick=True, seed=0)
    for key in ("rmse_gpoe", "rmse_nle", "rmse_moe", "rmse_best_expert", "n_experts"):
        assert np.isfinite(r.metrics[key]) and key in r.published
    # the fused prediction is a usable fit of sinc, with a handful of experts
    assert r.metrics["rmse_gpoe"] < 0.15 and 2 <= r.metrics["n_experts"] <= 8
    assert len(r.tables["conventions"]) == 4 and len(r.tables["lengthscale bound"]) == 5
    assert np.isfinite(r.metrics["rmse_gpoe_published_bound_shared"])
    # the global expert: an SGPR of the whole (500-sample) stream fused with the experts
    assert r.metrics["rmse_gpoe_published_bound_shared_global"] < 0.15
    # the library's defaults (that mode with the linear-mean global expert) fit it as well,
    # and an exact GP on all the samples beats the published bound's flat optimum
    assert r.metrics["rmse_gpoe_published_bound_defaults"] < 0.15
    assert r.metrics["rmse_default_published_bound_defaults"] < 0.15  # their rBCM fusion
    assert 0 < r.metrics["rmse_exact_gp"] < r.metrics["rmse_gpoe_published_bound"]
    assert r.figures["sinc_experts"][:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_quick_sarcos_runs_on_the_simulated_arm_without_faking_sarcos():
    r = ck.experiments.run("ogpoe-sarcos", quick=True, seed=0)
    assert "SARCOS files not found" in r.notes
    assert "rmse_ogpoe" not in r.published  # absolute SARCOS RMSEs need SARCOS
    assert r.metrics["nmse_ogpoe"] < 0.1  # it learns the arm's torque
    assert r.metrics["prediction_rate_hz"] > 0 and r.metrics["n_experts"] >= 1
    assert len(r.tables["lambda sweep"]) == 2 and len(r.tables["M sweep"]) == 2
    assert "sweeps" in r.figures
    # the reference refitted from other initial inducing inputs: two other fits, both reported
    lo, hi = r.metrics["offline_restart_ratio_min"], r.metrics["offline_restart_ratio_max"]
    assert 0 < lo < hi and "offline_restart_ratio_min/max" in r.notes
