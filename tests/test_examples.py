"""The scripts in examples/ run (slow: `pytest -m slow`); the ROS 2 node, which needs rclpy,
at least compiles."""

import importlib.util
import py_compile
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).parents[1] / "examples"


def _main(name):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.main


def test_every_example_compiles():
    scripts = sorted(EXAMPLES.glob("*.py"))
    assert {p.stem for p in scripts} >= {"own_ctr", "own_camera", "own_stream", "ros2_node"}
    for p in scripts:
        py_compile.compile(str(p), doraise=True)


@pytest.mark.slow
def test_own_ctr(capsys):
    assert _main("own_ctr")(["--steps", "8"]) == 0
    out = capsys.readouterr().out
    assert "converged True" in out and "200/200 converged" in out


@pytest.mark.slow
def test_own_camera(tmp_path, capsys):
    assert _main("own_camera")(["--out", str(tmp_path / "mask.png")]) == 0
    assert (tmp_path / "mask.png").is_file()
    assert "verdict: segmented" in capsys.readouterr().out


@pytest.mark.slow
def test_own_stream(tmp_path, capsys):
    out = tmp_path / "model.npz"
    assert _main("own_stream")(["--rate", "50", "--out", str(out)]) == 0
    assert out.is_file()
    assert "experts; one-step-ahead RMSE" in capsys.readouterr().out
