"""Exceptions and warnings of continuumkit."""

__all__ = ["ConvergenceError", "ConvergenceWarning"]


class ConvergenceError(RuntimeError):
    """A solver did not converge and the caller asked for an exception rather than a flag."""


class ConvergenceWarning(RuntimeWarning):
    """Some solves of a batch did not converge; their results are the last finite iterate."""
