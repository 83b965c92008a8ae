"""OGPoE: online generalized product of experts (chapter 3, RA-L 2022).

A stream of batches is partitioned by streaming DP-means (Eq. 3.7); each cluster owns a sparse GP
expert updated with the online variational free energy of Bui et al. (2017) on the samples the
batch gave it; predictions of all experts are fused by the generalized product of experts (Cao &
Fleet 2014) or another rule of
[`continuumkit.learning.aggregation`][continuumkit.learning.aggregation].

Per batch:
1. the first batch opens one cluster and fits one SGPR expert (Titsias bound) on all of it;
2. later batches are assigned by DP-means; a new cluster's expert starts from the posterior and
   hyperparameters of the expert whose cluster mean is nearest, then every cluster that received
   samples updates its expert with them (online bound; Z_b initialised from a mix of the old
   inducing inputs and the new samples; lengthscales bounded by ``lengthscale_bound * lambda``).

That is ``mode="published"``. The default, ``mode="shared"`` (an addition for time-ordered
streams such as a robot's), replaces the experts' own hyperparameters by one set fitted to a
uniform reservoir of the whole stream, initialises Z_b by variance, and fuses one more, global
expert: the SGPR posterior on that reservoir with an affine prior mean, by the robust BCM; it
holds at most 128 experts and updates at most 16 a batch (see `OGPoE`).

Inputs and outputs are standardised once (``standardize``), from the first batch given to
`OGPoE.partial_fit` or from all data given to `OGPoE.fit`, and never re-estimated
(the experts' inputs live in those units). A stream whose first batch covers a small part of
the later data (a robot that starts slowly) would then be cut into many small clusters: give the
scaling you know beforehand with ``input_scale`` (the workspace's centre and spread, or a fitted
scikit-learn ``StandardScaler``); without it a ``UserWarning`` says when a later batch lies
far outside the first batch's spread.
With a ``mean_function`` (for example a mechanics model of the robot) the experts learn the
residual y - m(x) and m is added back at prediction ("hybrid" model).
"""

from __future__ import annotations

import copy
import inspect
import time
import warnings
from pathlib import Path

import numpy as np

from continuumkit._validation import as_float_array, as_int, as_scalar
from continuumkit.learning.aggregation import AGGREGATIONS, fuse
from continuumkit.learning.dpmeans import DPMeans
from continuumkit.learning.expert_stack import ExpertStack
from continuumkit.learning.kernels import SquaredExponential
from continuumkit.learning.ogpoe_io import FORMAT_VERSION, load_model, save_model
from continuumkit.learning.ogpoe_options import (
    AUTO,
    FLAT_NAMES,
    GROUPS,
    FitOptions,
    SharedOptions,
    check_cap,
    is_auto,
)
from continuumkit.learning.scaling import check_scaled, given_scale, identity_scale, mean_std
from continuumkit.learning.shared_hyperparameters import SharedHyperparameters, affine_mean
from continuumkit.learning.sparse_gp import (
    MIN_PADDED_BATCH,
    GPState,
    check_forgetting,
    check_xy,
    fit_sgpr,
    initial_inducing_inputs,
    mix_inducing_inputs,
    osgpr_update,
    predict_state,
    swap_inducing_inputs,
)
from continuumkit.learning.update_plan import PendingSamples
from continuumkit.padding import bucket_size
from continuumkit.params import Estimator

__all__ = [
    "FORMAT_VERSION",
    "PREDICT_CHUNK",
    "SHARED_MAX_BATCH_UPDATES",
    "SHARED_MAX_EXPERTS",
    "OGPoE",
]

#: queries per compiled prediction call over all experts: a larger batch runs in chunks of this
#: size and a smaller one is padded to a power of two (>= 8), as is the number of experts, so
#: predictions of any batch size reuse a few compiled programs (one per power of two)
PREDICT_CHUNK = 256
_STANDARDIZE = (True, False, "inputs", "outputs")
#: ``mode``: the published per-expert hyperparameters, or one set shared by all experts
MODES = ("published", "shared")
#: the shared mode's capacity (``max_experts`` / ``max_batch_updates`` "auto"): at most this many
#: experts, and this many expert updates per batch. Neither bound is reached on the streams the
#: defaults were measured on (at most 68 experts and 13 updates in a batch of 100: the SARCOS-like
#: 5,000-sample stream); they bound the model's size and a batch's cost on any stream
SHARED_MAX_EXPERTS = 128
SHARED_MAX_BATCH_UPDATES = 16
#: a later batch this many first-batch standard deviations out warns that the scaling is off
_SCALE_WARNING = 10.0


class OGPoE(Estimator):
    """Online generalized product of sparse GP experts.

    The research options whose defaults the OGPoE methods page settled are grouped in
    ``fitting`` and ``shared``. The parameters they replaced (``lengthscale_bound``,
    ``distance``, ``min_noise_variance``, ``min_signal_variance``, ``inducing_refresh``,
    ``max_batch_updates``, ``reservoir_size``, ``global_expert``, ``global_mean``,
    ``shared_starts``, ``shared_refit_growth``) are still accepted, by the constructor and by
    ``set_params``, with a DeprecationWarning, and read as attributes of the model.

    Args:
        num_inducing: M, inducing inputs per expert.
        cluster_size: DP-means lambda, in (standardised) input units.
        aggregation: default fusion rule, one of ``gpoe, poe, bcm, rbcm, nle, moe``, or
            ``"auto"`` (the default): ``rbcm`` when the global expert is fused (the shared
            mode's default), ``gpoe`` otherwise (the published method). Why: with the global
            expert the robust BCM's prior correction lets a confident expert, the global one
            off the training trajectory, outweigh the local experts' extrapolations instead
            of being averaged with them; it lowered the mean nMSE ratio to the offline SGPR on
            the arm's trajectory streams from 1.20 to 0.94 (1,500 samples, eight seeds) and
            the sinc toy's RMSE on every one of ten seeds, and changed the CTR's and the
            SARCOS-like streams' by under 1 % (see the OGPoE methods page).
        mean_function: optional callable X (n, D) -> (n,) or (n, p) prior mean in output units;
            the experts then learn the residual.
        standardize: True (inputs and outputs), ``"inputs"``, ``"outputs"`` or False.
        max_experts: cap on the number of experts (further samples join the nearest cluster),
            None for none. ``"auto"`` (the default): `SHARED_MAX_EXPERTS` (128) in the
            shared mode, none in the published one (the source has none).
        max_iter: optimiser iterations (projected L-BFGS steps) per expert update.
        seed: seeds the inducing-input initialisation.
        input_scale: ``(mean, std)`` of the inputs, each (D,) (std > 0), or an object with
            ``mean_`` and ``scale_`` (a fitted ``StandardScaler``): the input standardisation to
            use instead of estimating it from the data. Needs ``standardize`` True or
            ``"inputs"``.
        forgetting: gamma in (0, 1]: at each update of an expert its old data are down-weighted
            by gamma (their noise variance divided by it; see
            [`osgpr_update`][continuumkit.learning.sparse_gp.osgpr_update]), so the model can
            unlearn a target that changed. 1 (the default) is the method as published, which never
            forgets. An addition to the source.
        mode: ``"shared"`` (the default; an addition to the source, for time-ordered streams
            such as a robot's trajectories): one set of hyperparameters for all experts,
            fitted by SGPR to a uniform random sample of the whole stream
            ([`shared_hyperparameters`][continuumkit.learning.shared_hyperparameters]:
            refitted at the first batch and whenever the samples seen have grown by
            ``shared_refit_growth`` since), Z_b chosen by variance
            ([`swap_inducing_inputs`][continuumkit.learning.sparse_gp.swap_inducing_inputs]), each
            expert update optimising its inducing inputs only (``inducing_refresh`` is not used),
            and by default the global expert below fused with the local ones. ``"published"``: the
            method as published, every expert optimising its own hyperparameters and inducing inputs
            on the online bound at each update, Z_b initialised by ``inducing_refresh``; the
            reproduction experiments run it. On the simulated arm's trajectory streams
            (``ogpoe-trajectories``, scored on trajectories the model was not trained on) the
            defaults' nMSE averaged 1.08x an offline SGPR's (6,000 samples, ten stream seeds; 1.40x
            fused by GPoE) where the published method's averaged 1.92x, and 1.06x against 15x on the
            CTR's tip stream; on a SARCOS-like stream tested on its own distribution the published
            method is better (RMSE 0.74x against 0.92x the offline SGPR's on 5,000 samples, two
            seeds), and much better on data without time order (the same samples shuffled: 0.74x
            against 1.83x): for a data set replayed in random order use ``mode="published"``; see
            the OGPoE methods page.
        fitting: how each expert is fitted and what a batch may cost, a
            [`FitOptions`][continuumkit.learning.ogpoe_options.FitOptions] (None: its
            defaults): the lengthscale bound, the DP-means distance, the variance floors, the
            published mode's inducing refresh, the expert updates per batch.
        shared: the shared mode's global fit, a
            [`SharedOptions`][continuumkit.learning.ogpoe_options.SharedOptions] (None: its
            defaults): the reservoir, the global expert and its mean, the refits' starts and
            schedule.

    Examples:
        >>> import numpy as np
        >>> x = np.linspace(-4, 4, 200)[:, None]
        >>> model = OGPoE(num_inducing=10, cluster_size=1.0, standardize=False)
        >>> model = model.fit(x, np.sinc(x[:, 0]), batch_size=20)
        >>> bool(np.abs(model.predict([[1.5]])[0] - np.sinc(1.5)) < 0.05)
        True
    """

    def __init__(
        self,
        num_inducing: int = 50,
        cluster_size: float = 3.5,
        aggregation: str = "auto",
        mean_function=None,
        standardize: bool | str = True,
        input_scale=None,
        max_experts: int | str | None = "auto",
        max_iter: int = 100,
        forgetting: float = 1.0,
        seed: int = 0,
        mode: str = "shared",
        fitting: FitOptions | None = None,
        shared: SharedOptions | None = None,
        **deprecated,
    ):
        self.num_inducing = num_inducing
        self.cluster_size = cluster_size
        self.aggregation = aggregation
        self.mean_function = mean_function
        self.standardize = standardize
        self.input_scale = input_scale
        self.max_experts = max_experts
        self.max_iter = max_iter
        self.forgetting = forgetting
        self.seed = seed
        self.mode = mode
        self.fitting = fitting
        self.shared = shared
        if deprecated:
            self._set_flat(deprecated)

    @classmethod
    def _param_names(cls) -> list[str]:
        names = inspect.signature(cls.__init__).parameters
        return sorted(n for n in names if n not in ("self", "deprecated"))

    def _set_flat(self, flat: dict) -> None:
        """Former parameters of their own (`FLAT_NAMES`) into copies of their option groups."""
        for name, value in flat.items():
            if name not in FLAT_NAMES:
                raise TypeError(f"OGPoE got an unexpected keyword argument {name!r}")
            group, field = FLAT_NAMES[name]
            warnings.warn(
                f"OGPoE({name}=...) is deprecated: pass {group}="
                f"{GROUPS[group].__name__}({field}=...)",
                DeprecationWarning,
                stacklevel=3,
            )
            current = getattr(self, group)
            options = GROUPS[group]() if current is None else copy.copy(current)
            setattr(options, field, value)
            setattr(self, group, options)

    def set_params(self, **params):
        """scikit-learn's ``set_params``; ``"fitting__<option>"`` and ``"shared__<option>"`` set
        an option (starting from the defaults when the group is None)."""
        flat = {k: params.pop(k) for k in list(params) if k in FLAT_NAMES}
        if flat:
            self._set_flat(flat)
        for group, cls in GROUPS.items():
            if getattr(self, group) is None and any(k.startswith(f"{group}__") for k in params):
                setattr(self, group, cls())
        return super().set_params(**params)

    @classmethod
    def _from_params(cls, params: dict, mean_function=None) -> OGPoE:
        """A model from the flat parameters of a saved file (the options under their former
        names), without deprecation warnings."""
        top = {k: v for k, v in params.items() if k not in FLAT_NAMES}
        groups: dict[str, dict] = {}
        for name, (group, field) in FLAT_NAMES.items():
            default = getattr(_DEFAULT_OPTIONS[group], field)
            if name in params and not _same_option(params[name], default):
                groups.setdefault(group, {})[field] = params[name]
        options = {g: GROUPS[g](**kw) for g, kw in groups.items()}
        return cls(**top, **options, mean_function=mean_function)

    # ------------------------------------------------------------ parameters

    def _check_params(self):
        as_int(self.num_inducing, "num_inducing", minimum=1)
        as_scalar(self.cluster_size, "cluster_size", positive=True)
        if not (self.aggregation in AGGREGATIONS or is_auto(self.aggregation)):
            raise ValueError(
                f"aggregation must be one of {(*AGGREGATIONS, AUTO)}, got {self.aggregation!r}"
            )
        if self.mean_function is not None and not callable(self.mean_function):
            raise TypeError("mean_function must be callable or None")
        if not any(self.standardize is s or self.standardize == s for s in _STANDARDIZE):
            raise ValueError(f"standardize must be one of {_STANDARDIZE}, got {self.standardize!r}")
        check_cap(self.max_experts, "max_experts")
        as_int(self.max_iter, "max_iter", minimum=0)
        for group, cls in GROUPS.items():
            options = getattr(self, group)
            if options is not None and not isinstance(options, cls):
                raise TypeError(f"{group} must be a {cls.__name__} or None, got {options!r}")
            (options if options is not None else cls()).check()
        check_forgetting(self.forgetting)
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")
        if self._global_on and self.mode != "shared":
            raise ValueError("global_expert=True needs mode='shared' (it uses its reservoir)")
        if self.global_mean == "linear" and not self._global_on:
            raise ValueError("global_mean='linear' needs global_expert=True (it is its mean)")
        self._given_input_scale(None)

    def _given_input_scale(self, n_features):
        """``input_scale`` as (mean, std) float arrays (None when not given), checked."""
        return given_scale(self.input_scale, self.standardize, n_features)

    @property
    def _global_on(self) -> bool:
        """Whether the global expert is fused (``global_expert``, "auto" resolved by mode)."""
        if is_auto(self.global_expert):
            # the reservoir never forgets: a model told to forget (forgetting < 1) goes without
            return self.mode == "shared" and float(self.forgetting) == 1.0
        return bool(self.global_expert)

    @property
    def _global_mean(self) -> str:
        """The global expert's prior mean (``global_mean``, "auto" resolved)."""
        if is_auto(self.global_mean):
            return "linear" if self._global_on else "zero"
        return self.global_mean

    @property
    def _aggregation(self) -> str:
        """The default fusion rule (``aggregation``, "auto" resolved: ``rbcm`` with the global
        expert, ``gpoe`` without)."""
        if is_auto(self.aggregation):
            return "rbcm" if self._global_on else "gpoe"
        return self.aggregation

    def _cap(self, value, shared_cap: int) -> int | None:
        """A capacity parameter, "auto" resolved: ``shared_cap`` in the shared mode, no cap in
        the published one."""
        if is_auto(value):
            return shared_cap if self.mode == "shared" else None
        return value

    @property
    def _max_experts(self) -> int | None:
        return self._cap(self.max_experts, SHARED_MAX_EXPERTS)

    @property
    def _max_batch_updates(self) -> int | None:
        return self._cap(self.max_batch_updates, SHARED_MAX_BATCH_UPDATES)

    @property
    def _lengthscale_max(self):
        if self.lengthscale_bound is None:
            return None
        return float(self.lengthscale_bound) * float(self.cluster_size)

    # ------------------------------------------------------------ data handling

    def _check_xy(self, X, y):
        X, Y = check_xy(X, y, self.n_features_in_ if self.is_fitted else None)
        if self.is_fitted and Y.shape[1] != self.n_outputs_:
            raise ValueError(f"y must have {self.n_outputs_} output column(s), got {Y.shape[1]}")
        return X, Y

    def _prior_mean(self, X, p):
        if self.mean_function is None:
            return np.zeros((X.shape[0], p))
        m = np.asarray(self.mean_function(X), dtype=float)
        if m.ndim == 1:
            m = m[:, None]
        if m.shape != (X.shape[0], p):
            raise ValueError(f"mean_function returned shape {m.shape}, expected {(X.shape[0], p)}")
        if not np.all(np.isfinite(m)):
            raise ValueError("mean_function returned non-finite values")
        return m

    def _set_scaling(self, X, R):
        s = self.standardize
        inputs = s is True or s == "inputs"
        outputs = s is True or s == "outputs"
        given = self._given_input_scale(X.shape[1])
        if given is not None:
            self.x_mean_, self.x_scale_ = given
        else:
            self.x_mean_, self.x_scale_ = mean_std(X) if inputs else identity_scale(X.shape[1])
        self._scale_from_batch = given is None and inputs
        self.y_mean_, self.y_scale_ = mean_std(R) if outputs else identity_scale(R.shape[1])

    @property
    def is_fitted(self) -> bool:
        return hasattr(self, "experts_") and len(self.experts_) > 0

    @property
    def n_experts(self) -> int:
        return len(self.experts_) if self.is_fitted else 0

    @property
    def pending_samples(self) -> int:
        """Samples seen but not yet in any expert: with ``max_batch_updates``, those waiting
        for their expert's next update (0 without it, and before any data)."""
        return self._pending.n_samples if self.is_fitted else 0

    @property
    def cluster_centers_(self) -> np.ndarray:
        """Cluster means in input units, (K, D)."""
        return self._dp.cluster_centers_ * self.x_scale_ + self.x_mean_

    # ------------------------------------------------------------ training

    def fit(self, X, y, batch_size: int = 100, progress=None):
        """Stream (X, y) in order in batches of ``batch_size``; standardisation from all of it.

        ``progress(done, total)`` is called after each batch when given.
        """
        self._check_params()
        batch_size = as_int(batch_size, "batch_size", minimum=1)
        self._reset()
        X, Y = self._check_xy(X, y)
        self._squeeze = np.ndim(y) == 1
        self._set_scaling(X, Y - self._prior_mean(X, Y.shape[1]))
        self._scale_from_batch = False  # the scaling is from all the data
        n_batches = -(-X.shape[0] // batch_size)
        for b in range(n_batches):
            sl = slice(b * batch_size, (b + 1) * batch_size)
            self.partial_fit(X[sl], Y[sl] if not self._squeeze else Y[sl, 0])
            if progress is not None:
                progress(b + 1, n_batches)
        return self

    def _reset(self):
        for attr in (
            "experts_",
            "_dp",
            "x_mean_",
            "_stack",
            "_pending",
            "_shared",
            "_global",
            "history_",
            "_scale_from_batch",
            "_warned_scale",
        ):
            if hasattr(self, attr):
                delattr(self, attr)

    def partial_fit(self, X, y):
        """Process one batch: assign it with DP-means and update the experts it touches."""
        t0 = time.perf_counter()
        if not self.is_fitted:
            self._check_params()
            X, Y = self._check_xy(X, y)
            self._squeeze = getattr(self, "_squeeze", np.ndim(y) == 1)
            R = Y - self._prior_mean(X, Y.shape[1])
            if not hasattr(self, "x_mean_"):
                self._set_scaling(X, R)
            self.n_features_in_, self.n_outputs_ = X.shape[1], Y.shape[1]
            self._rng = np.random.default_rng(self.seed)
            self._dp = DPMeans(self.cluster_size, self.distance, self._max_experts)
            Xs, Rs = self._scale(X, R)
            self._shared = None
            self._global = None
            if self.mode == "shared":
                self._shared = SharedHyperparameters(
                    self.reservoir_size,
                    self.num_inducing,
                    self.max_iter,
                    self.seed,
                    self.shared_starts,
                    self.shared_refit_growth,
                )
                self._refit_shared(Xs, Rs)
            self._dp.add_cluster(Xs)
            self.experts_ = [self._initial_expert(Xs, Rs)]
            self._pending = PendingSamples(self.num_inducing)
            self.history_ = {
                "n_experts": [1],
                "update_s": [],
                "n_seen": [X.shape[0]],
                "experts_updated": [1],
                "dropped_samples": [0],
            }
            self.n_batches_ = 1
        else:
            X, Y = self._check_xy(X, y)
            Xs, Rs = self._scale(X, Y - self._prior_mean(X, Y.shape[1]))
            if self._shared is not None:
                self._refit_shared(Xs, Rs)
            n_before = self._dp.n_clusters
            centers_before = self._dp.cluster_centers_.copy()
            labels = self._dp.partial_fit(Xs)
            for k in range(n_before, self._dp.n_clusters):
                # a new expert inherits the posterior of the nearest existing one
                d = np.linalg.norm(centers_before - self._dp.cluster_centers_[k], axis=1)
                self.experts_.append(self.experts_[int(np.argmin(d))])
            updates, dropped = self._pending.plan(labels, Xs, Rs, self._max_batch_updates)
            for k, Xk, Rk in updates:
                self.experts_[k] = self._update_expert(self.experts_[k], Xk, Rk)
            self.n_batches_ += 1
            # (files saved before these entries existed lack them)
            self.history_.setdefault("experts_updated", []).append(len(updates))
            self.history_.setdefault("dropped_samples", []).append(int(dropped))
            self.history_["n_experts"].append(self.n_experts)
            self.history_["n_seen"].append(self.history_["n_seen"][-1] + X.shape[0])
        self.history_["update_s"].append(time.perf_counter() - t0)
        self._stack = None
        return self

    def warm_up(self, max_samples: int = 512) -> OGPoE:
        """Compile the expert-update programs for every padded sample count a batch of up to
        ``max_samples`` samples can give an expert (with ``max_batch_updates``, plus the
        samples an expert may have waiting, ``4 * num_inducing``), so that no update of a
        running stream stops to compile.

        An expert's new samples are padded to a power of two (at least 32) and each padded size
        is its own program; which sizes a stream reaches depends on how DP-means splits its
        batches, so a few batches of the stream do not reliably reach them all. Each size is
        compiled by one update of the first expert on placeholder samples (its inducing inputs
        repeated, zero targets); the result is discarded and the model, its random state
        included, is left as it was. (The shared mode's reservoir fit and global posterior are
        padded to ``reservoir_size``: the first batch has compiled them.) With a persistent
        compilation cache a later process loads the programs instead of compiling them. For an
        `OnlineLearner` give its ``max_merge``.

        Raises:
            RuntimeError: the model is not fitted (its shapes are not known yet).
        """
        max_samples = as_int(max_samples, "max_samples", minimum=1)
        if not self.is_fitted:
            raise RuntimeError("OGPoE is not fitted yet: call partial_fit or fit first")
        if self._max_batch_updates is not None:
            max_samples += self._pending.capacity  # waiting samples join the next update
        state = self.experts_[0]
        rng = copy.deepcopy(self._rng)
        try:
            size = bucket_size(1, minimum=MIN_PADDED_BATCH)
            while True:
                rows = np.resize(np.arange(state.inducing_inputs.shape[0]), size)
                Xs = state.inducing_inputs[rows]
                self._update_expert(state, Xs, np.zeros((size, self.n_outputs_)))
                if size >= max_samples:
                    break
                size *= 2
        finally:
            self._rng = rng
        return self

    def _scale(self, X, R):
        Xs, Rs = (X - self.x_mean_) / self.x_scale_, (R - self.y_mean_) / self.y_scale_
        check_scaled(X=Xs, y=Rs)
        if getattr(self, "_scale_from_batch", False) and not getattr(self, "_warned_scale", False):
            spread = float(np.max(np.abs(Xs)))
            if spread > _SCALE_WARNING:
                self._warned_scale = True
                warnings.warn(
                    f"a batch lies {spread:.3g} standard deviations of the first batch from "
                    "its mean: the input scaling estimated from the first batch does not cover "
                    "the stream, so DP-means will open many small clusters; give the scaling "
                    "with OGPoE(input_scale=(mean, std)) (or call fit on representative data)",
                    UserWarning,
                    stacklevel=3,
                )
        return Xs, Rs

    def _refit_shared(self, Xs, Rs):
        """Offer the batch to the shared fit's reservoir; refit when due."""
        if self._shared.add(Xs, Rs):
            self._shared.fit(self.min_noise_variance, self.min_signal_variance)
        if self._global_on:
            self._shared.follow(Xs)
            self._global = self._global_posterior()

    def _global_posterior(self) -> tuple[GPState, np.ndarray | None]:
        """The global expert's posterior and its linear mean's weights (None for zero)."""
        return self._shared.posterior(
            self.min_noise_variance, self.min_signal_variance, linear=self._global_mean == "linear"
        )

    def _initial_expert(self, Xs, Rs) -> GPState:
        n, D = Xs.shape
        Z = initial_inducing_inputs(Xs, int(self.num_inducing), self._rng)
        ell = np.full(D, float(self.cluster_size))
        if self._lengthscale_max is not None:
            ell = np.minimum(ell, 0.5 * self._lengthscale_max)
        var = float(np.mean(Rs.var(axis=0))) if n > 1 else 1.0
        var = var if var > 1e-12 else 1.0
        return fit_sgpr(
            Xs,
            Rs,
            Z,
            SquaredExponential(ell, var),
            0.1 * var,
            lengthscale_max=self._lengthscale_max,
            min_noise_variance=self.min_noise_variance,
            min_signal_variance=self.min_signal_variance,
            max_iter=self.max_iter,
        )

    def _update_expert(self, state, Xs, Rs) -> GPState:
        options = dict(
            lengthscale_max=self._lengthscale_max,
            min_noise_variance=self.min_noise_variance,
            min_signal_variance=self.min_signal_variance,
            forgetting=self.forgetting,
        )
        if self._shared is not None:
            kernel, noise = self._shared.kernel(self._lengthscale_max)
            Z = swap_inducing_inputs(state.inducing_inputs, Xs, kernel)
            return osgpr_update(
                state,
                Xs,
                Rs,
                Z,
                kernel=kernel,
                noise_variance=noise,
                max_iter=self.max_iter,
                fix_hyperparameters=True,
                **options,
            )
        fractions = np.atleast_1d(np.asarray(self.inducing_refresh, dtype=float))
        candidates = [
            mix_inducing_inputs(state.inducing_inputs, Xs, self._rng, fraction=float(f))
            for f in fractions
        ]
        if len(candidates) > 1:  # start from the initial Z_b with the best bound
            bounds = [
                osgpr_update(state, Xs, Rs, Z, optimize=False, **options).lower_bound
                for Z in candidates
            ]
            Z = candidates[int(np.nanargmax(bounds))]
        else:
            Z = candidates[0]
        return osgpr_update(state, Xs, Rs, Z, max_iter=self.max_iter, **options)

    # ------------------------------------------------------------ prediction

    def _stacked(self) -> ExpertStack:
        """The experts stacked for prediction (`ExpertStack`), built once per change of
        the experts."""
        if getattr(self, "_stack", None) is None:
            self._stack = ExpertStack(self.experts_)
        return self._stack

    def predict_experts(self, X):
        """Every expert's latent mean (K, n, p) and standard deviation (K, n), in output units
        (the mean function included)."""
        X, means, var = self._experts_scaled(X)
        prior = self._prior_mean(X, self.n_outputs_)
        means = means * self.y_scale_ + self.y_mean_ + prior[None]
        std = np.sqrt(var) * np.sqrt(np.mean(self.y_scale_**2))
        return means, std

    def _experts_scaled(self, X):
        if not self.is_fitted:
            raise RuntimeError("OGPoE is not fitted yet: call partial_fit or fit first")
        X = as_float_array(X, "X", trailing=(self.n_features_in_,), ndim=2)
        Xs = (X - self.x_mean_) / self.x_scale_
        means, var = self._stacked().predict_all(Xs, PREDICT_CHUNK)
        return X, means, var

    def _nearest_scaled(self, X, k, chunk=4096):
        """Predictions of each input's k nearest experts: (k, n, p), (k, n), distances, priors."""
        if not self.is_fitted:
            raise RuntimeError("OGPoE is not fitted yet: call partial_fit or fit first")
        X = as_float_array(X, "X", trailing=(self.n_features_in_,), ndim=2)
        Xs = (X - self.x_mean_) / self.x_scale_
        d = self._dp.distances(Xs)  # (n, K)
        idx = np.argpartition(d, k - 1, axis=1)[:, :k]  # (n, k)
        stack, n = self._stacked(), X.shape[0]
        pairs_x = np.repeat(np.arange(n), k)
        means, var = stack.predict_pairs(idx.reshape(-1), Xs[pairs_x], chunk)
        means = means.reshape(n, k, -1).transpose(1, 0, 2)
        var = var.reshape(n, k).T
        dist = d[np.arange(n)[:, None], idx].T
        return X, means, var, dist, stack.prior_variance[idx].T

    def _with_global(self, X, means, var, prior_var):
        """The experts' predictions with the global expert's appended as one more expert."""
        g, weights = self._global
        Xs = (X - self.x_mean_) / self.x_scale_
        gm, gv = predict_state(g, Xs)
        if weights is not None:
            gm = gm + affine_mean(Xs, weights)
        means = np.concatenate([means, gm[None]])
        var = np.concatenate([var, gv[None]])
        if prior_var.ndim == 1:
            prior_var = np.append(prior_var, g.variance)
        else:
            prior_var = np.vstack([prior_var, np.full(prior_var.shape[1], g.variance)])
        return means, var, prior_var

    def predict(
        self,
        X,
        return_std: bool = False,
        aggregation: str | None = None,
        nearest: int | None = None,
    ):
        """Fused prediction at X: mean (n,) for a 1-D target or (n, p); with ``return_std`` also
        the latent standard deviation (n,) (shared by the outputs; in the units of a 1-D target,
        the rms output scale otherwise).

        ``nearest``: fuse, for each test input, only the experts whose cluster centres are the
        ``nearest`` closest (default: all). With many experts this bounds the cost of a query;
        far experts predict close to their prior, so GPoE gives them a weight near zero anyway
        and the fused prediction hardly changes (measured in the ``ogpoe-sarcos`` experiment).

        Before any data, a model with a ``mean_function`` predicts that mean function (a
        standard deviation is not defined yet and ``return_std`` raises).
        """
        method = self._aggregation if aggregation is None else aggregation
        if method not in AGGREGATIONS:
            raise ValueError(f"aggregation must be one of {AGGREGATIONS}, got {method!r}")
        if not self.is_fitted and self.mean_function is not None and not return_std:
            X = as_float_array(X, "X", ndim=2)
            m = np.asarray(self.mean_function(X), dtype=float)
            return m[:, 0] if m.ndim == 2 and m.shape[1] == 1 else m
        if nearest is not None:
            as_int(nearest, "nearest", minimum=1)
        if nearest is not None and self.is_fitted and nearest < len(self.experts_):
            X, means, var, distances, prior_var = self._nearest_scaled(X, nearest)
        else:
            X, means, var = self._experts_scaled(X)
            prior_var = self._stacked().prior_variance
            distances = None
            if method in ("nle", "moe"):
                distances = self._dp.distances((X - self.x_mean_) / self.x_scale_).T
        if self._global is not None and method not in ("nle", "moe"):
            means, var, prior_var = self._with_global(X, means, var, prior_var)
        # the experts' predictions are float64 of consistent shapes by construction
        mean, fused_var, _ = fuse(
            method, means, var, prior_var, distances, float(self.cluster_size)
        )
        mean = mean * self.y_scale_ + self.y_mean_ + self._prior_mean(X, self.n_outputs_)
        if self._squeeze:
            mean = mean[:, 0]
        if not return_std:
            return mean
        return mean, np.sqrt(fused_var) * np.sqrt(np.mean(self.y_scale_**2))

    def snapshot(self) -> OGPoE:
        """An independent copy for serving predictions while this one keeps training (experts
        are immutable, so this is cheap)."""
        other = copy.copy(self)
        if self.is_fitted:
            other.experts_ = list(self.experts_)
            other._dp = copy.deepcopy(self._dp)
            other.history_ = {k: list(v) for k, v in self.history_.items()}
            other._rng = copy.deepcopy(self._rng)
            other._pending = self._pending.copy()
            other._shared = None if self._shared is None else self._shared.copy()
        return other

    # ------------------------------------------------------------ persistence

    def _params(self):
        scale = self._given_input_scale(None)
        return {
            "num_inducing": self.num_inducing,
            "cluster_size": self.cluster_size,
            "aggregation": self.aggregation,
            "lengthscale_bound": self.lengthscale_bound,
            "standardize": self.standardize,
            "max_experts": self.max_experts,
            "distance": self.distance,
            "max_iter": self.max_iter,
            "min_noise_variance": self.min_noise_variance,
            "min_signal_variance": self.min_signal_variance,
            "inducing_refresh": np.atleast_1d(self.inducing_refresh).tolist(),
            "seed": self.seed,
            "forgetting": self.forgetting,
            "input_scale": None if scale is None else [a.tolist() for a in scale],
            "max_batch_updates": self.max_batch_updates,
            "mode": self.mode,
            "reservoir_size": self.reservoir_size,
            "global_expert": AUTO if is_auto(self.global_expert) else bool(self.global_expert),
            "global_mean": self.global_mean,
            "shared_starts": self.shared_starts,
            "shared_refit_growth": self.shared_refit_growth,
        }

    def save(self, path) -> Path:
        """Write the fitted model to one ``.npz`` (format version `FORMAT_VERSION`).

        The mean function is code, not data: it is not saved and must be given again to
        `load`.
        """
        return save_model(self, path)

    @classmethod
    def load(cls, path, mean_function=None) -> OGPoE:
        """Read a model written by `save`; predictions and further training continue
        exactly as from the saved model.

        Every entry is checked (shapes consistent with each other, finite, variances and scales
        positive, parameters in their ranges) before the model is built.

        Raises:
            FileNotFoundError: no such file.
            ValueError: the file is truncated, corrupt, of another format or version, or holds
                inconsistent or out-of-range state; the message starts with the path.
        """
        return load_model(cls, path, mean_function)


#: the option groups' defaults, read where a group is None
_DEFAULT_OPTIONS = {group: cls() for group, cls in GROUPS.items()}


def _same_option(value, default) -> bool:
    """Whether a saved option is its default (a saved inducing_refresh is a list)."""
    if isinstance(value, (list, tuple)) and not isinstance(default, (list, tuple, str)):
        return len(value) == 1 and value[0] == default
    return type(value) is type(default) and value == default


def _option(group: str, field: str) -> property:
    def get(self):
        options = getattr(self, group)
        return getattr(options if options is not None else _DEFAULT_OPTIONS[group], field)

    get.__doc__ = f"``{group}.{field}`` (its former parameter of its own, read-only)."
    return property(get)


# the former parameters as read-only attributes: what the model's code and older callers read
for _name, (_group, _field) in FLAT_NAMES.items():
    setattr(OGPoE, _name, _option(_group, _field))
