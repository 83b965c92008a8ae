"""Figures without pyplot, so the library never switches a user's matplotlib backend.

The experiments draw on `matplotlib.figure.Figure` objects built here and render them to
PNG ([`continuumkit.result.figure_png`][continuumkit.result.figure_png]);
nothing is registered with pyplot, so an interactive session keeps its backend and its open windows.
"""

from __future__ import annotations

from matplotlib.figure import Figure

__all__ = ["figure", "subplots"]


def figure(figsize=None, **kwargs) -> Figure:
    """A new figure (``pyplot.figure``'s arguments)."""
    return Figure(figsize=figsize, **kwargs)


def subplots(
    nrows=1, ncols=1, *, figsize=None, sharex=False, sharey=False, subplot_kw=None, **fig_kw
):
    """A new figure and its grid of axes, as ``pyplot.subplots`` returns them."""
    fig = Figure(figsize=figsize, **fig_kw)
    axes = fig.subplots(nrows, ncols, sharex=sharex, sharey=sharey, subplot_kw=subplot_kw)
    return fig, axes
