"""The README's Python examples and the docstring examples run and say what they claim."""

import doctest
import importlib
import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
DOCS = README.parent / "docs"

SRC = README.parent / "src"


def _modules_with_examples():
    """Every module of the package whose docstrings hold a ``>>>`` example (found, not listed,
    so a new example cannot be left untested)."""
    names = []
    for path in sorted((SRC / "continuumkit").rglob("*.py")):
        if ">>> " in path.read_text():
            parts = path.relative_to(SRC).with_suffix("").parts
            names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


MODULES = _modules_with_examples()


def test_readme_python_blocks_run():
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks, "README has no python examples"
    for block in blocks:
        exec(compile(block, str(README), "exec"), {})


def test_docs_python_blocks_run_and_pages_are_in_the_nav():
    pages = sorted(DOCS.rglob("*.md"))
    assert len(pages) >= 10
    nav = (README.parent / "mkdocs.yml").read_text()
    for page in pages:
        assert str(page.relative_to(DOCS)) in nav, f"{page} is not in mkdocs.yml's nav"
        for block in re.findall(r"```python\n(.*?)```", page.read_text(), flags=re.S):
            exec(compile(block, str(page), "exec"), {})
        # the project's docs stand on their own: no pointers to files outside the repository
        assert "specs/" not in page.read_text() and "DESIGN.md" not in page.read_text()


def test_readme_states_the_two_commands():
    text = README.read_text()
    assert "pip install . && continuumkit reproduce --quick" in text
    assert "pip install '.[test]' && pytest" in text


def test_the_examples_are_found():
    assert len(MODULES) >= 15 and "continuumkit.geometry" in MODULES


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    failures, tried = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert tried > 0 and failures == 0


def test_citation_file_matches_the_package():
    import continuumkit

    text = (README.parent / "CITATION.cff").read_text()
    assert re.search(r"^version: (.+)$", text, flags=re.M).group(1) == continuumkit.__version__
    assert "type: thesis" in text and "University of California San Diego" in text
    for name in ("LICENSE", "CHANGELOG.md", "src/continuumkit/py.typed"):
        assert (README.parent / name).is_file(), name
