"""The record an experiment returns, [`continuumkit.result`][continuumkit.result]: moved there,
below the experiments, so that a replay of a recording returns one without importing them;
importable here as before."""

from continuumkit.result import DEFAULT_TOLERANCE, ComparisonRow, Result, figure_png

__all__ = ["DEFAULT_TOLERANCE", "ComparisonRow", "Result", "figure_png"]
