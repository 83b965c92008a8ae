"""sweep_map: serial by default, a spawned local pool when asked; results in order."""

import math

from continuumkit.experiments.parallel import sweep_map

# a function the spawned workers can import by name (test modules are not importable there)
_factorial = math.factorial


def test_serial_default(monkeypatch):
    monkeypatch.delenv("CONTINUUMKIT_SWEEP_WORKERS", raising=False)
    calls = []
    assert sweep_map(_factorial, [1, 2, 3], progress=lambda d, t: calls.append((d, t))) == [1, 2, 6]
    assert calls == [(1, 3), (2, 3), (3, 3)]


def test_local_pool(monkeypatch):
    monkeypatch.setenv("CONTINUUMKIT_SWEEP_WORKERS", "2")
    assert sweep_map(_factorial, [3, 1, 4]) == [6, 1, 24]
