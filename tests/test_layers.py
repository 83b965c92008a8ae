"""The layers of docs/design.md, read from its drawing: every module imports only modules of its
own layer or of the layers above it (imports inside functions included)."""

import ast
import re
from pathlib import Path

import pytest

SRC = Path(__file__).parents[1] / "src" / "continuumkit"
DESIGN = Path(__file__).parents[1] / "docs" / "design.md"


def _modules() -> set[str]:
    """The top-level modules and packages of continuumkit (private helpers left out)."""
    names = {p.stem for p in SRC.glob("*.py")} | {p.name for p in SRC.iterdir() if p.is_dir()}
    return {n for n in names if not n.startswith("_")}


def layers() -> dict[str, int]:
    """Module -> layer index (0 the top) from the drawing: the first code block of the design
    page, its layers separated by lines holding only "|"; a name inside parentheses or a
    description word is not a module."""
    block = DESIGN.read_text().split("```")[1]
    known = _modules()
    out, level = {}, 0
    for line in block.splitlines():
        if line.strip() == "|":
            level += 1
            continue
        for name in re.sub(r"\([^)]*\)", " ", line).split():
            if name in known:
                out[name] = level
    return out


def _imports(path: Path):
    """The continuumkit modules a file imports: (top-level name, line)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            parts = node.module.split(".")
            if parts[0] != "continuumkit":
                continue
            if len(parts) > 1:
                yield parts[1], node.lineno
            else:  # from continuumkit import kinematics, ...
                for alias in node.names:
                    yield alias.name, node.lineno
        elif isinstance(node, ast.Import):
            for alias in node.names:
                parts = alias.name.split(".")
                if parts[0] == "continuumkit" and len(parts) > 1:
                    yield parts[1], node.lineno


def test_the_drawing_places_every_module():
    drawn = layers()
    assert set(drawn) == _modules(), f"not in the drawing: {sorted(_modules() - set(drawn))}"
    # the drawing has its five layers, the real-robot packages beside the simulators
    assert max(drawn.values()) == 4
    assert drawn["sim"] == drawn["playback"] == drawn["io"] == drawn["loop"]
    assert drawn["learning"] < drawn["sim"] < drawn["experiments"]


def offenders(src: Path, drawn: dict[str, int]) -> list[str]:
    """Every import under ``src`` of a module below the importer's layer."""
    out = []
    for path in sorted(src.rglob("*.py")):
        rel = path.relative_to(src)
        me = rel.parts[0].removesuffix(".py")
        if me not in drawn:  # the package's own __init__ and the private helpers
            continue
        for name, line in _imports(path):
            if name in drawn and drawn[name] > drawn[me]:
                out.append(f"{rel.as_posix()}:{line} imports {name} ({drawn[name]} > {drawn[me]})")
    return out


def test_every_import_goes_up_or_sideways():
    found = offenders(SRC, layers())
    assert not found, "\n".join(found)


@pytest.mark.parametrize("package", ["io", "loop", "playback"])
def test_the_real_robot_layer_does_not_import_the_experiments(package):
    target = SRC / package
    files = sorted(target.rglob("*.py")) if target.is_dir() else [target.with_suffix(".py")]
    assert files
    names = {name for f in files for name, _ in _imports(f)}
    assert "experiments" not in names and "cli" not in names


def test_the_rule_finds_an_offender(tmp_path):
    """The check can fail: a method importing the simulators inside a function is caught, and
    the simulators importing a method is not."""
    (tmp_path / "learning").mkdir()
    (tmp_path / "learning" / "bad.py").write_text(
        "def f():\n    from continuumkit.sim import GrowingWorld\n"
    )
    (tmp_path / "sim.py").write_text("import continuumkit.learning.ogpoe\n")
    assert offenders(tmp_path, layers()) == ["learning/bad.py:2 imports sim (3 > 2)"]
