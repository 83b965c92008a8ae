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
from pathlib import Path

import numpy as np

from continuumkit._validation import as_int, as_scalar
from continuumkit.learning.aggregation import AGGREGATIONS
from continuumkit.learning.dpmeans import DPMeans
from continuumkit.learning.ogpoe_experts import (
    initial_expert,
    refit_shared,
    update_expert,
    warm_up_updates,
)
from continuumkit.learning.ogpoe_io import FORMAT_VERSION, load_model, save_model
from continuumkit.learning.ogpoe_options import (
    AUTO,
    FLAT_NAMES,
    GROUPS,
    FitOptions,
    SharedOptions,
    add_former_attributes,
    check_cap,
    from_flat,
    is_auto,
    set_former,
)
from continuumkit.learning.ogpoe_prediction import PREDICT_CHUNK, experts, fused, prior_mean
from continuumkit.learning.scaling import fix_scaling, given_scale, scale_batch
from continuumkit.learning.shared_hyperparameters import SharedHyperparameters
from continuumkit.learning.sparse_gp import check_forgetting, check_xy
from continuumkit.learning.update_plan import PendingSamples
from continuumkit.params import Estimator

__all__ = [
    "FORMAT_VERSION",
    "PREDICT_CHUNK",
    "SHARED_MAX_BATCH_UPDATES",
    "SHARED_MAX_EXPERTS",
    "OGPoE",
]

_STANDARDIZE = (True, False, "inputs", "outputs")
#: ``mode``: the published per-expert hyperparameters, or one set shared by all experts
MODES = ("published", "shared")
#: the shared mode's capacity (``max_experts`` / ``max_batch_updates`` "auto"): at most this many
#: experts, and this many expert updates per batch. Neither bound is reached on the streams the
#: defaults were measured on (at most 68 experts and 13 updates in a batch of 100: the SARCOS-like
#: 5,000-sample stream); they bound the model's size and a batch's cost on any stream
SHARED_MAX_EXPERTS = 128
SHARED_MAX_BATCH_UPDATES = 16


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
            mode's default), ``gpoe`` otherwise (the published method): with the global expert the
            robust BCM's prior correction lets a confident expert outweigh the local experts'
            extrapolations (the mean nMSE ratio to an offline SGPR on the arm's trajectory
            streams 0.94 against 1.20 by GPoE; the OGPoE methods page has the runs).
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
            ([`swap_inducing_inputs`][continuumkit.learning.inducing.swap_inducing_inputs]), each
            expert update optimising its inducing inputs only (``inducing_refresh`` is not used),
            and by default the global expert below fused with the local ones. ``"published"``: the
            method as published, every expert optimising its own hyperparameters and inducing inputs
            on the online bound at each update, Z_b initialised by ``inducing_refresh``; the
            reproduction experiments run it. The shared mode generalises better off a robot's
            trajectories; the published one is better on data without time order (a data set
            replayed in random order): the OGPoE methods page compares them on the arm, CTR and
            SARCOS-like streams.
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
        set_former(self, flat, stacklevel=4)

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
        return cls(**from_flat(params), mean_function=mean_function)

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
        given_scale(self.input_scale, self.standardize)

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

    @property
    def _max_experts(self) -> int | None:
        """``max_experts``, "auto" resolved (`SHARED_MAX_EXPERTS` in the shared mode)."""
        shared = self.mode == "shared"
        return (
            (SHARED_MAX_EXPERTS if shared else None)
            if is_auto(self.max_experts)
            else self.max_experts
        )

    @property
    def _max_batch_updates(self) -> int | None:
        """``max_batch_updates``, "auto" resolved (`SHARED_MAX_BATCH_UPDATES` when shared)."""
        cap, shared = self.max_batch_updates, self.mode == "shared"
        return (SHARED_MAX_BATCH_UPDATES if shared else None) if is_auto(cap) else cap

    # ------------------------------------------------------------ data handling

    def _check_xy(self, X, y):
        X, Y = check_xy(X, y, self.n_features_in_ if self.is_fitted else None)
        if self.is_fitted and Y.shape[1] != self.n_outputs_:
            raise ValueError(f"y must have {self.n_outputs_} output column(s), got {Y.shape[1]}")
        return X, Y

    def _prior_mean(self, X, p):
        return prior_mean(self.mean_function, X, p)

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
        fix_scaling(self, X, Y - self._prior_mean(X, Y.shape[1]))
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
                fix_scaling(self, X, R)
            self.n_features_in_, self.n_outputs_ = X.shape[1], Y.shape[1]
            self._rng = np.random.default_rng(self.seed)
            self._dp = DPMeans(self.cluster_size, self.distance, self._max_experts)
            Xs, Rs = scale_batch(self, X, R)
            self._shared = None
            self._global = None
            if self.mode == "shared":
                self._shared = SharedHyperparameters.for_model(self)
                refit_shared(self, Xs, Rs)
            self._dp.add_cluster(Xs)
            self.experts_ = [initial_expert(self, Xs, Rs)]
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
            Xs, Rs = scale_batch(self, X, Y - self._prior_mean(X, Y.shape[1]))
            if self._shared is not None:
                refit_shared(self, Xs, Rs)
            n_before = self._dp.n_clusters
            centers_before = self._dp.cluster_centers_.copy()
            labels = self._dp.partial_fit(Xs)
            for k in range(n_before, self._dp.n_clusters):
                # a new expert inherits the posterior of the nearest existing one
                d = np.linalg.norm(centers_before - self._dp.cluster_centers_[k], axis=1)
                self.experts_.append(self.experts_[int(np.argmin(d))])
            updates, dropped = self._pending.plan(labels, Xs, Rs, self._max_batch_updates)
            for k, Xk, Rk in updates:
                self.experts_[k] = update_expert(self, self.experts_[k], Xk, Rk)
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
        warm_up_updates(self, max_samples)
        return self

    # ------------------------------------------------------------ prediction

    def predict_experts(self, X):
        """Every expert's latent mean (K, n, p) and standard deviation (K, n), in output units
        (the mean function included)."""
        return experts(self, X)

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
        return fused(self, X, return_std, aggregation, nearest)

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


add_former_attributes(OGPoE)
