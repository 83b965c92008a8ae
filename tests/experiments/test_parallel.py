"""sweep_map: serial by default, a spawned local pool when asked; results in order."""

from continuumkit.experiments.parallel import sweep_map


def _square(x):
    return x * x


def test_serial_default(monkeypatch):
    monkeypatch.delenv("CONTINUUMKIT_SWEEP_WORKERS", raising=False)
    calls = []
    assert sweep_map(_square, [1, 2, 3], progress=lambda d, t: calls.append((d, t))) == [1, 4, 9]
    assert calls == [(1, 3), (2, 3), (3, 3)]


def test_local_pool(monkeypatch):
    monkeypatch.setenv("CONTINUUMKIT_SWEEP_WORKERS", "2")
    assert sweep_map(_square, [3, 1, 2]) == [9, 1, 4]
