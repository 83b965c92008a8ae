"""The internal API has public names: no module imports another module's underscore name."""

import re
from pathlib import Path

import numpy as np

from continuumkit.padding import bucket_size, padded_chunks

SRC = Path(__file__).resolve().parents[1] / "src" / "continuumkit"

# `from continuumkit.x import _name` (one line or inside parentheses), `package._name`, and
# imports of underscore modules other than the package-wide `_validation`
_IMPORT = re.compile(r"^from (continuumkit[\w.]*) import (\([^)]*\)|[^\n]*)", re.M)
_ATTRIBUTE = re.compile(
    r"\b(geometry|kinematics|dynamics|vision|learning|sim|control|localization)\._[a-z]"
)


def test_no_module_imports_an_underscore_name_of_another():
    offenders = []
    for path in SRC.rglob("*.py"):
        text = path.read_text()
        for module, names in _IMPORT.findall(text):
            private = [n for n in re.split(r"[\s,()]+", names) if n.startswith("_")]
            hidden = any(part.startswith("_") for part in module.split(".")[1:])
            if private or (hidden and module != "continuumkit._validation"):
                offenders.append(f"{path.relative_to(SRC)}: from {module} import {private}")
        offenders += [f"{path.relative_to(SRC)}: {m.group(0)}" for m in _ATTRIBUTE.finditer(text)]
    assert offenders == []


def test_padding_sizes_and_chunks_cover_every_row_once():
    assert [bucket_size(n) for n in (0, 1, 8, 9, 100, 128, 129)] == [8, 8, 8, 16, 128, 128, 256]
    assert bucket_size(3, minimum=1) == 4
    for n, size in ((1, 8), (8, 8), (21, 8), (300, 256)):
        chunks = list(padded_chunks(n, size))
        assert all(idx.shape == (size,) for _, idx in chunks)
        real = np.concatenate([idx[:rows] for rows, idx in chunks])
        np.testing.assert_array_equal(real, np.arange(n))
        for rows, idx in chunks:  # padding repeats the chunk's first row
            assert np.all(idx[rows:] == idx[0])


def test_the_library_never_switches_the_matplotlib_backend():
    offenders = [
        str(p.relative_to(SRC)) for p in SRC.rglob("*.py") if "matplotlib.use(" in p.read_text()
    ]
    assert offenders == []


def test_experiment_figures_leave_pyplot_alone():
    import matplotlib
    import matplotlib.pyplot as plt

    import continuumkit as ck

    backend = matplotlib.get_backend()
    before = plt.get_fignums()
    result = ck.experiments.run("cc-fixture", quick=True)
    assert result.figures and all(png[:4] == b"\x89PNG" for png in result.figures.values())
    assert matplotlib.get_backend() == backend
    assert plt.get_fignums() == before  # no figure registered with (or left open in) pyplot
