"""Finished experiment runs on disk, so an interrupted reproduction resumes where it stopped.

``continuumkit reproduce`` writes each [`Result`][continuumkit.result.Result] as soon
as it finishes to ``<out>/runs/<name>-seed<seed>[-quick].pkl`` (written to a temporary name and
renamed, so a file is either complete or absent); ``--resume`` loads the runs already there and
runs only the rest. Failed runs are not stored: a resume tries them again.
"""

from __future__ import annotations

import os
import pickle
from pathlib import Path

from continuumkit.result import Result

__all__ = ["RunStore", "parse_seeds"]


class RunStore:
    """The ``runs/`` folder of a report directory."""

    def __init__(self, out_dir):
        self.folder = Path(out_dir) / "runs"

    def path(self, name: str, seed: int, quick: bool) -> Path:
        return self.folder / f"{name}-seed{seed}{'-quick' if quick else ''}.pkl"

    def save(self, result: Result) -> Path:
        self.folder.mkdir(parents=True, exist_ok=True)
        path = self.path(result.name, result.seed, result.quick)
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        with open(tmp, "wb") as f:
            pickle.dump(result, f, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, path)
        return path

    def load(self, name: str, seed: int, quick: bool) -> Result | None:
        """The stored run, or None (absent, unreadable, or not a run of this experiment)."""
        path = self.path(name, seed, quick)
        try:
            with open(path, "rb") as f:
                result = pickle.load(f)
        except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError):
            return None
        if not isinstance(result, Result) or (result.name, result.seed, result.quick) != (
            name,
            seed,
            quick,
        ):
            return None
        return result


def parse_seeds(text: str) -> list[int]:
    """Seeds from ``"0-9"``, ``"3"`` or ``"0,2,5-7"`` (ascending, no repeats).

    Raises:
        ValueError: for anything else, or a negative or reversed range.
    """
    seeds: set[int] = set()
    for part in str(text).split(","):
        part = part.strip()
        lo, sep, hi = part.partition("-")
        try:
            a = int(lo)
            b = int(hi) if sep else a
        except ValueError:
            raise ValueError(f"seeds must look like '0-9' or '0,3,5', got {text!r}") from None
        if a < 0 or b < a:
            raise ValueError(f"seed ranges must be ascending and >= 0, got {part!r}")
        seeds.update(range(a, b + 1))
    return sorted(seeds)
