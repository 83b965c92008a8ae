"""record then replay: the estimator errors of a replayed recording equal the live run's."""

import numpy as np
import pytest

pytest.importorskip("rosbags")

from continuumkit.cli import main
from continuumkit.io import RecordingError
from continuumkit.playback import load_config, record, replay

ERRORS = ("_error_median_mm", "_error_mean_mm", "_error_p95_mm", "_error_max_mm")


def _same(live, replayed, prefix, rtol):
    for k in ERRORS:
        np.testing.assert_allclose(replayed[prefix + k], live[prefix + k], rtol=rtol)
    assert replayed["n_samples"] == live["n_samples"]


@pytest.mark.parametrize("fmt", ["mcap", "ros1", "csv"])
def test_magnet_replay_reproduces_the_live_localization_errors(tmp_path, fmt):
    name = {"mcap": "reach", "ros1": "reach.bag", "csv": "reach.csv"}[fmt]
    rec = record("growing-reach-free", tmp_path / name, seed=3, format=fmt)
    result = replay(rec.path)
    # the same readings at the same stamps, warm-started in the same order: the same solves
    # (CSV stores the decimal repr of every float, which round-trips exactly too)
    _same(rec.live_metrics, result.metrics, "localization", rtol=1e-12)
    assert result.metrics["converged_fraction"] == 1.0
    assert result.metrics["localization_error_median_mm"] < 2.0


def test_observer_replay_reproduces_the_live_errors(tmp_path):
    rec = record("cable-step", tmp_path / "step", seed=1, format="sqlite3")
    result = replay(rec.path)
    # stamps go through integer nanoseconds: dt differs from the live one by < 1e-9 s
    _same(rec.live_metrics, result.metrics, "observer_tip", rtol=1e-6)
    assert "replay" in result.figures


def test_ogpoe_ctr_replay_reproduces_the_deterministic_learning(tmp_path):
    rec = record("ogpoe-ctr-free", tmp_path / "ctr", seed=0)
    result = replay(rec.path)
    for k, v in rec.live_metrics.items():
        np.testing.assert_allclose(result.metrics[k], v, rtol=1e-12, err_msg=k)
    # the published claim's direction holds on the recording: hybrid below analytic
    assert result.metrics["hybrid_error_mean_mm"] < 0.5 * result.metrics["analytic_error_mean_mm"]


def test_segmentation_replay_reproduces_the_live_iou(tmp_path):
    rec = record("segmentation-ctr", tmp_path / "seg", seed=0, format="sqlite3")
    result = replay(rec.path)
    for k in ("iou_unoptimised_mean", "iou_optimised_mean", "iou_optimised_min"):
        assert result.metrics[k] == rec.live_metrics[k]  # the same pixels: the same answer
    assert result.metrics["iou_optimised_mean"] > result.metrics["iou_unoptimised_mean"] + 0.2


def test_cli_record_and_replay(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["record", "cable-step", "--out", str(out)]) == 0
    assert out.exists() and (tmp_path / "run.toml").exists()
    assert main(["replay", str(out), "--out", str(tmp_path / "report")]) == 0
    assert (tmp_path / "report" / "report.md").exists()
    assert main(["record", "cable-step", "--out", str(out)]) == 1  # never overwrites
    assert "exists" in capsys.readouterr().err


def test_a_configuration_naming_a_missing_topic_is_refused(tmp_path, capsys):
    rec = record("cable-step", tmp_path / "step", seed=0)
    text = rec.config_path.read_text().replace("/motor/pull", "/motor/pulls")
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    with pytest.raises(RecordingError, match=r"no topic '/motor/pulls'"):
        replay(rec.path, config=bad)
    assert main(["replay", str(rec.path), "--config", str(bad)]) == 1
    assert "/motor/pulls" in capsys.readouterr().err
    # a method whose topics are not of the recording's types
    wrong = (
        'method = "magnet"\n[magnet]\nsensor_topics = ["/motor/joint_states"]\n'
        "sensor_positions = [[0, 0, 0]]\n"
    )
    with pytest.raises(ValueError, match="must hold 3-axis magnetic fields"):
        replay(rec.path, config_text=wrong)


def test_configuration_errors_are_named(tmp_path):
    with pytest.raises(ValueError, match="method must be one of"):
        load_config(text='method = "kalman"\n')
    with pytest.raises(ValueError, match=r"\[magnet\] lacks sensor_positions"):
        load_config(text='method = "magnet"\n[magnet]\nsensor_topics = ["/a"]\n')
    with pytest.raises(ValueError, match="not valid TOML"):
        load_config(text="method = \n")
    with pytest.raises(FileNotFoundError, match=r"nope\.toml"):
        load_config(tmp_path / "nope.toml")
