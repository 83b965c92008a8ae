"""The README's Python examples and the docstring examples run and say what they claim."""

import doctest
import importlib
import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"

MODULES = [
    "continuumkit.geometry",
    "continuumkit.kinematics.constant_curvature",
    "continuumkit.kinematics.rod",
    "continuumkit.kinematics.concentric_tube",
    "continuumkit.kinematics.vine",
    "continuumkit.control.jacobian",
    "continuumkit.control.trajectory",
    "continuumkit.sim.growing",
    "continuumkit.dynamics.cable_driven",
    "continuumkit.vision.camera",
    "continuumkit.vision.silhouette",
    "continuumkit.vision.metrics",
]


def test_readme_python_blocks_run():
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks, "README has no python examples"
    for block in blocks:
        exec(compile(block, str(README), "exec"), {})


def test_readme_states_the_two_commands():
    text = README.read_text()
    assert "pip install . && continuumkit reproduce --quick" in text
    assert "pip install '.[test]' && pytest" in text


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    failures, tried = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert tried > 0 and failures == 0
