"""The research options of [`OGPoE`][continuumkit.learning.ogpoe.OGPoE], grouped: how each expert is
fitted and what a batch may cost (`FitOptions`), and the shared mode's global fit
(`SharedOptions`). Their defaults were settled on the streams of the OGPoE methods page; a user
rarely sets them. Both are estimators' parameters in the scikit-learn way: ``OGPoE(shared=
SharedOptions(reservoir_size=1500))``, ``model.set_params(shared__starts=3)``, ``clone`` copies
them.

>>> from continuumkit.learning import OGPoE, SharedOptions
>>> model = OGPoE(num_inducing=20, shared=SharedOptions(reservoir_size=1500, starts=3))
>>> model.get_params()["shared__reservoir_size"]
1500
"""

from __future__ import annotations

import copy
import warnings

import numpy as np

from continuumkit._validation import as_float_array, as_int, as_scalar
from continuumkit.learning.dpmeans import DISTANCES
from continuumkit.params import Estimator

__all__ = ["AUTO", "FLAT_NAMES", "GLOBAL_MEANS", "FitOptions", "SharedOptions"]

#: the value that `OGPoE` resolves by its ``mode`` (``global_expert``, ``global_mean``,
#: ``max_batch_updates``, and OGPoE's ``aggregation`` and ``max_experts``)
AUTO = "auto"
#: ``SharedOptions.global_mean``: the global expert's prior mean
GLOBAL_MEANS = ("zero", "linear")


def is_auto(value) -> bool:
    return isinstance(value, str) and value == AUTO


class _Options(Estimator):
    """Options compare equal when their type and parameters are."""

    def __eq__(self, other) -> bool:
        return type(other) is type(self) and self.get_params() == other.get_params()

    __hash__ = None  # mutable (set_params)


class FitOptions(_Options):
    """How each expert of an `OGPoE` is fitted, and how much one batch may cost.

    Args:
        lengthscale_bound: lengthscales are bounded by ``lengthscale_bound * cluster_size``
            (the source's l_i <= 2 lambda); None for no bound.
        distance: DP-means convention, ``"euclidean"`` (|x - mu| > lambda opens a cluster) or
            ``"squared"`` (|x - mu|^2 > lambda, Kulis & Jordan).
        min_noise_variance: lower bound of the noise variance (standardised output units).
        min_signal_variance: lower bound of each expert's signal variance sf^2 (standardised
            output units). A batch that is mostly noise (a flat stretch of the target) would
            otherwise drive sf^2 towards 0, where its log-space gradient vanishes and the expert,
            and every expert that inherits from it, stops learning.
        inducing_refresh: fraction(s) of an expert's inducing inputs replaced by new samples to
            initialise Z_b at each update of the published mode (at least one, at most one per
            sample). With several, the initial Z_b whose bound is highest is used (one bound
            evaluation each). Why: the best fraction depends on the problem: on one 21-D update
            (M = 50, batch 100) 0.1 reached a bound of 94 in 100 L-BFGS-B iterations and 0.5 only
            -124, while on the 1-D sinc toy (M = 10) 0.5 fits better (GPoE RMSE 0.058 vs 0.090
            with 0.1 and 0.067 with the three candidates 0.1, 0.25, 0.5; quick run, 2 seeds).
        max_batch_updates: at most this many expert updates per batch (None: every expert
            the batch touches, as published): the experts with the most samples are updated and
            the others' samples wait for their next update (at most ``4 * num_inducing`` per
            expert, the newest; older ones are dropped and counted in
            ``history_["dropped_samples"]``), so a batch costs at most this many updates of at
            most batch + 4 M samples
            ([`continuumkit.learning.update_plan`][continuumkit.learning.update_plan]). An addition
            to the source. ``"auto"`` (the default): 16 (``SHARED_MAX_BATCH_UPDATES``) in the
            shared mode, none in the published one. On the streams the defaults were measured on
            it is not reached (at most 13 updates in a batch, the SARCOS-like stream of 5,000
            samples; 6 on the arm's trajectories); on a shuffled stream it is (see the OGPoE
            methods page).
    """

    def __init__(
        self,
        lengthscale_bound: float | None = 2.0,
        distance: str = "euclidean",
        min_noise_variance: float = 1e-6,
        min_signal_variance: float = 1e-2,
        inducing_refresh=0.5,
        max_batch_updates: int | str | None = AUTO,
    ):
        self.lengthscale_bound = lengthscale_bound
        self.distance = distance
        self.min_noise_variance = min_noise_variance
        self.min_signal_variance = min_signal_variance
        self.inducing_refresh = inducing_refresh
        self.max_batch_updates = max_batch_updates

    def check(self) -> None:
        """Raise ValueError / TypeError naming the option that is invalid."""
        if self.lengthscale_bound is not None:
            as_scalar(self.lengthscale_bound, "lengthscale_bound", positive=True)
        if self.distance not in DISTANCES:
            raise ValueError(f"distance must be one of {DISTANCES}, got {self.distance!r}")
        as_scalar(self.min_noise_variance, "min_noise_variance", positive=True)
        as_scalar(self.min_signal_variance, "min_signal_variance", positive=True)
        r = as_float_array(self.inducing_refresh, "inducing_refresh")
        if r.ndim > 1 or r.size == 0 or np.any(r < 0) or np.any(r > 1):
            raise ValueError(f"inducing_refresh must be fraction(s) in [0, 1], got {r}")
        check_cap(self.max_batch_updates, "max_batch_updates")


class SharedOptions(_Options):
    """The global fit of an `OGPoE` in its shared mode (``mode="shared"``, the default), all
    additions to the source.

    Args:
        reservoir_size: samples of the uniform reservoir of the whole stream that the shared
            hyperparameters are fitted to (and the global expert's data).
        global_expert: add one more expert to the fusion: the SGPR posterior on the reservoir,
            with the shared hyperparameters uncapped by ``lengthscale_bound``. ``"auto"`` (the
            default): on, unless the model's ``forgetting`` < 1 (the reservoir is a uniform
            sample of everything seen, which a model told to forget must not fall back on). The
            local experts refine it where they have data; far from them it keeps the fused
            prediction close to a global GP's instead of the prior. Its cost per batch is one
            posterior on ``reservoir_size`` samples (no optimisation); the rules ``nle`` and
            ``moe``, which pick experts by cluster distance, do not use it. On the arm's
            trajectory streams it lowered the nMSE ratio to the offline SGPR (see the OGPoE
            methods page).
        global_mean: the global expert's prior mean, ``"zero"``, ``"linear"`` or ``"auto"``
            (the default: linear when the global expert is on). Linear: a ridge least-squares
            affine map fitted to the reservoir at every batch (the slopes penalised by
            ``AFFINE_RIDGE`` n, ``shared_hyperparameters.fit_affine_mean``), the SGPR posterior
            then modelling the residual. Far from the data the global expert, and with it the
            fused prediction, then extrapolates that plane instead of reverting to the output
            mean, as a robot's inverse dynamics does in the joint accelerations (linear in them).
            On the arm's trajectory streams it lowered the mean nMSE ratio to the offline SGPR
            over eight seeds (1.41 -> 1.31 on 6,000 samples, 1.00 -> 0.85 on 1,500); inside the
            trained range the local experts dominate and it changes little (sinc toy, ten seeds:
            GPoE RMSE 0.0578 with it and without). ``"linear"`` needs the global expert.
        starts: fits of each shared refit from other random initial inducing inputs, the highest
            collapsed bound on the reservoir kept. 1 (the default) is one fit. A refit happens
            O(log n) times over a stream of n samples, so each start costs one SGPR on
            ``reservoir_size`` samples that often. On the arm's 6,000-sample trajectory streams 3
            starts on a 1,500-sample reservoir lowered the nMSE ratio to the offline SGPR, on its
            1,500-sample streams they raised it (see the OGPoE methods page).
        refit_growth: refit the shared set whenever the samples seen have grown by this factor
            since the last fit (> 1). 2 (the default) doubles, so the last refit of a stream of
            n samples saw at least n / 2 of them; a smaller factor refits more often (about
            log(n) / log(factor) refits in all) and covers more of the stream's tail. With 1.41,
            three starts and a 1,500-sample reservoir the mean nMSE ratio to an offline SGPR on
            the arm's trajectory streams fell from 1.16 to 0.92 (6,000 samples) and from 1.05 to
            0.95 (1,500), three model seeds per stream, while the slowest batch, a refit, took
            1.75 s against 0.33 s on one core (see the OGPoE methods page).
    """

    def __init__(
        self,
        reservoir_size: int = 500,
        global_expert: bool | str = AUTO,
        global_mean: str = AUTO,
        starts: int = 1,
        refit_growth: float = 2.0,
    ):
        self.reservoir_size = reservoir_size
        self.global_expert = global_expert
        self.global_mean = global_mean
        self.starts = starts
        self.refit_growth = refit_growth

    def check(self) -> None:
        """Raise ValueError / TypeError naming the option that is invalid."""
        as_int(self.reservoir_size, "reservoir_size", minimum=2)
        as_int(self.starts, "starts", minimum=1)
        growth = as_scalar(self.refit_growth, "refit_growth", positive=True)
        if not growth > 1:
            raise ValueError(f"refit_growth must be > 1, got {growth}")
        if not (isinstance(self.global_expert, (bool, np.bool_)) or is_auto(self.global_expert)):
            raise TypeError(
                f"global_expert must be True, False or 'auto', got {self.global_expert!r}"
            )
        if not (self.global_mean in GLOBAL_MEANS or is_auto(self.global_mean)):
            raise ValueError(
                f"global_mean must be one of {(*GLOBAL_MEANS, AUTO)}, got {self.global_mean!r}"
            )


def check_cap(value, name: str) -> None:
    """A capacity: a positive integer, None (no cap) or "auto"."""
    if value is None or is_auto(value):
        return
    if isinstance(value, str):
        raise TypeError(f"{name} must be an integer, None or 'auto', got {value!r}")
    as_int(value, name, minimum=1)


#: OGPoE's former constructor parameters -> (its option group, the option's name). They are
#: still accepted by `OGPoE` and its ``set_params`` (with a DeprecationWarning) and stored under
#: these names in saved files, which older files share.
FLAT_NAMES = {
    "lengthscale_bound": ("fitting", "lengthscale_bound"),
    "distance": ("fitting", "distance"),
    "min_noise_variance": ("fitting", "min_noise_variance"),
    "min_signal_variance": ("fitting", "min_signal_variance"),
    "inducing_refresh": ("fitting", "inducing_refresh"),
    "max_batch_updates": ("fitting", "max_batch_updates"),
    "reservoir_size": ("shared", "reservoir_size"),
    "global_expert": ("shared", "global_expert"),
    "global_mean": ("shared", "global_mean"),
    "shared_starts": ("shared", "starts"),
    "shared_refit_growth": ("shared", "refit_growth"),
}
#: the option groups' classes, by OGPoE's parameter name
GROUPS = {"fitting": FitOptions, "shared": SharedOptions}
#: the option groups' defaults, read where a group is None
DEFAULT_OPTIONS = {group: cls() for group, cls in GROUPS.items()}


def set_former(model, flat: dict, stacklevel: int) -> None:
    """Set former parameters of their own (`FLAT_NAMES`) on ``model`` as options, in copies of
    their groups, each with a DeprecationWarning (``stacklevel`` as for ``warnings.warn`` from
    here)."""
    for name, value in flat.items():
        if name not in FLAT_NAMES:
            raise TypeError(f"OGPoE got an unexpected keyword argument {name!r}")
        group, field = FLAT_NAMES[name]
        warnings.warn(
            f"OGPoE({name}=...) is deprecated: pass {group}={GROUPS[group].__name__}({field}=...)",
            DeprecationWarning,
            stacklevel=stacklevel,
        )
        current = getattr(model, group)
        options = GROUPS[group]() if current is None else copy.copy(current)
        setattr(options, field, value)
        setattr(model, group, options)


def from_flat(params: dict) -> dict:
    """A saved file's flat parameters (the options under their former names) as constructor
    arguments: the top-level parameters, and a group for each group with an option that is not
    its default."""
    top = {k: v for k, v in params.items() if k not in FLAT_NAMES}
    groups: dict[str, dict] = {}
    for name, (group, field) in FLAT_NAMES.items():
        if name in params and not _same_option(
            params[name], getattr(DEFAULT_OPTIONS[group], field)
        ):
            groups.setdefault(group, {})[field] = params[name]
    return {**top, **{g: GROUPS[g](**kw) for g, kw in groups.items()}}


def _same_option(value, default) -> bool:
    """Whether a saved option is its default (a saved inducing_refresh is a list)."""
    if isinstance(value, (list, tuple)) and not isinstance(default, (list, tuple, str)):
        return len(value) == 1 and value[0] == default
    return type(value) is type(default) and value == default


def _former(group: str, field: str) -> property:
    def get(self):
        options = getattr(self, group)
        return getattr(options if options is not None else DEFAULT_OPTIONS[group], field)

    get.__doc__ = f"``{group}.{field}`` (its former parameter of its own, read-only)."
    return property(get)


def add_former_attributes(cls) -> None:
    """The former parameters as read-only attributes of ``cls``: what the model's code and older
    callers read."""
    for name, (group, field) in FLAT_NAMES.items():
        setattr(cls, name, _former(group, field))
