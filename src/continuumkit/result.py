"""The record an experiment returns: measured values beside the published ones.

A `Result` is plain data (floats, strings, PNG bytes) so that it pickles across processes
and serialises to JSON for the report.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass, field
from typing import Any

__all__ = ["DEFAULT_TOLERANCE", "ComparisonRow", "Result", "figure_png"]

#: Relative slack used by `Result.comparison` when an experiment gives no tolerance of its
#: own: a lower-is-better metric passes when measured <= published * (1 + tolerance).
DEFAULT_TOLERANCE = 0.10


@dataclass(frozen=True)
class ComparisonRow:
    """One row of a report table."""

    key: str
    measured: float
    published: float | None
    source: str
    direction: str  # "lower", "higher" or "match"
    tolerance: float
    #: measured / published, None without a published value (or when it is 0)
    ratio: float | None
    #: None when there is no published value to compare with
    passed: bool | None


@dataclass
class Result:
    """What one experiment measured, next to what the dissertation published.

    Attributes:
        name: registered experiment name, e.g. ``"cc-fixture"``.
        description: one line saying what is measured; `run`
            fills it from the catalog.
        metrics: measured values; keys say the quantity and unit (``"tip_error_max_m"``).
        published: reference values with the same keys as the metrics they compare with.
        sources: where each published value comes from (``"Table 3.1"``, ``"spec fixture"``).
        higher_is_better: keys where larger is better; all others are lower-is-better unless in
            ``matched``.
        matched: keys where the measured value should *equal* the published one (fixtures).
        tolerances: relative tolerance per key for pass/fail (default `DEFAULT_TOLERANCE`).
        figures: PNG bytes by figure name; matplotlib Figures given here are rendered with
            `figure_png` (and closed) on construction.
        tables: extra tables by title, each a list of rows (dicts with the same keys).
        notes: free text for the report (model mismatch chosen, caveats).
        seed, quick, params, wall_time_s: how it was run.
    """

    name: str
    metrics: dict[str, float]
    description: str = ""
    published: dict[str, float] = field(default_factory=dict)
    sources: dict[str, str] = field(default_factory=dict)
    higher_is_better: frozenset[str] = frozenset()
    matched: frozenset[str] = frozenset()
    tolerances: dict[str, float] = field(default_factory=dict)
    figures: dict[str, bytes] = field(default_factory=dict)
    tables: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    notes: str = ""
    seed: int = 0
    quick: bool = False
    params: dict[str, Any] = field(default_factory=dict)
    wall_time_s: float = float("nan")

    def __post_init__(self):
        unknown = set(self.published) - set(self.metrics)
        if unknown:
            raise ValueError(f"published values without a measured metric: {sorted(unknown)}")
        self.metrics = {k: float(v) for k, v in self.metrics.items()}
        self.published = {k: float(v) for k, v in self.published.items()}
        self.higher_is_better = frozenset(self.higher_is_better)
        self.matched = frozenset(self.matched)
        for key, fig in list(self.figures.items()):
            if hasattr(fig, "savefig"):  # a matplotlib Figure: render once, keep the bytes
                self.figures[key] = figure_png(fig)
            elif not isinstance(fig, bytes):
                raise TypeError(f"figures[{key!r}] must be PNG bytes or a matplotlib Figure")

    def direction(self, key: str) -> str:
        if key in self.matched:
            return "match"
        return "higher" if key in self.higher_is_better else "lower"

    def comparison(self) -> list[ComparisonRow]:
        """One row per metric: published value, ratio and pass/fail.

        Pass rules with relative tolerance t: lower-is-better passes when measured <= p (1 + t);
        higher-is-better when measured >= p (1 - t); matched when |measured - p| <= t |p|.
        A non-finite measurement never passes.
        """
        rows = []
        for key, m in self.metrics.items():
            p = self.published.get(key)
            tol = float(self.tolerances.get(key, DEFAULT_TOLERANCE))
            direction = self.direction(key)
            ratio = passed = None
            if p is not None:
                ratio = m / p if p != 0 else None
                if not math.isfinite(m):
                    passed = False
                elif direction == "lower":
                    passed = m <= p * (1 + tol) if p >= 0 else m <= p * (1 - tol)
                elif direction == "higher":
                    passed = m >= p * (1 - tol) if p >= 0 else m >= p * (1 + tol)
                else:
                    passed = abs(m - p) <= tol * abs(p)
            rows.append(
                ComparisonRow(key, m, p, self.sources.get(key, ""), direction, tol, ratio, passed)
            )
        return rows

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (figures left out)."""
        return {
            "name": self.name,
            "description": self.description,
            "metrics": self.metrics,
            "published": self.published,
            "sources": self.sources,
            "higher_is_better": sorted(self.higher_is_better),
            "matched": sorted(self.matched),
            "tolerances": self.tolerances,
            "tables": self.tables,
            "notes": self.notes,
            "seed": self.seed,
            "quick": self.quick,
            "params": self.params,
            "wall_time_s": self.wall_time_s,
            "figures": sorted(self.figures),
        }


def figure_png(fig, dpi: int = 110) -> bytes:
    """Render a matplotlib Figure to PNG bytes (and close it, if pyplot manages it)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    if getattr(fig.canvas, "manager", None) is not None:  # a pyplot figure a caller passed in
        import matplotlib.pyplot as plt

        plt.close(fig)
    return buf.getvalue()
