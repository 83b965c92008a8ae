"""Estimator parameters the scikit-learn way: ``get_params``, ``set_params``, ``clone``.

A class deriving from `Estimator` lists its parameters as explicit keyword arguments of
``__init__`` and stores each unchanged under the same name (validation happens at ``fit``, as
in scikit-learn). Then ``get_params`` reads them back, ``set_params`` changes them (nested
``"step__param"`` keys reach a parameter that is itself an estimator), `clone` builds an
unfitted copy, and ``sklearn.base.clone`` and grid searches work without scikit-learn being a
dependency.
"""

from __future__ import annotations

import copy
import inspect

__all__ = ["Estimator", "clone"]


class Estimator:
    """Mixin: the constructor's keyword arguments are the estimator's parameters."""

    @classmethod
    def _param_names(cls) -> list[str]:
        sig = inspect.signature(cls.__init__)
        names = []
        for name, p in sig.parameters.items():
            if name == "self":
                continue
            if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
                raise TypeError(f"{cls.__name__}.__init__ must list its parameters explicitly")
            names.append(name)
        return sorted(names)

    def get_params(self, deep: bool = True) -> dict:
        """The constructor's parameters and their current values (``deep``: also those of
        parameters that are estimators, as ``"name__param"``)."""
        out = {}
        for name in self._param_names():
            value = getattr(self, name)
            out[name] = value
            if deep and hasattr(value, "get_params") and not isinstance(value, type):
                out.update((f"{name}__{k}", v) for k, v in value.get_params(deep=True).items())
        return out

    def set_params(self, **params):
        """Set parameters by name (``"name__param"`` for a nested estimator); returns self.

        Raises:
            ValueError: for a name that is not a parameter.
        """
        valid = self._param_names()
        nested: dict[str, dict] = {}
        for key, value in params.items():
            name, _, sub = key.partition("__")
            if name not in valid:
                raise ValueError(
                    f"{name!r} is not a parameter of {type(self).__name__}; valid: {valid}"
                )
            if sub:
                nested.setdefault(name, {})[sub] = value
            else:
                setattr(self, name, value)
        for name, sub_params in nested.items():
            getattr(self, name).set_params(**sub_params)
        return self

    def __repr__(self) -> str:
        sig = inspect.signature(type(self).__init__)
        shown = []
        for name in self._param_names():
            value = getattr(self, name, None)
            default = sig.parameters[name].default
            if default is inspect.Parameter.empty or not _same(value, default):
                shown.append(f"{name}={value!r}")
        return f"{type(self).__name__}({', '.join(shown)})"


def _same(a, b) -> bool:
    try:
        return bool(a is b or a == b)
    except (TypeError, ValueError):  # arrays: ambiguous truth value
        return False


def clone(estimator: Estimator) -> Estimator:
    """A new, unfitted estimator with the same parameters (deep-copied, so the copy shares no
    mutable parameter with the original)."""
    if not hasattr(estimator, "get_params"):
        raise TypeError(f"cannot clone {type(estimator).__name__}: it has no get_params")
    params = {k: copy.deepcopy(v) for k, v in estimator.get_params(deep=False).items()}
    return type(estimator)(**params)
