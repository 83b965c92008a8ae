"""Saving and loading an [`OGPoE`][continuumkit.learning.OGPoE] (the package's save format,
[`continuumkit.savefile`][continuumkit.savefile], kind ``"ogpoe"``, format version
`FORMAT_VERSION`): every expert's posterior and hyperparameters, the DP-means clusters, the scaling,
the parameters, the history and the random generator's state, checked entry by entry on load."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from continuumkit.learning.dpmeans import DPMeans
from continuumkit.learning.ogpoe_experts import global_posterior
from continuumkit.learning.ogpoe_options import AUTO, is_auto
from continuumkit.learning.scaling import given_scale
from continuumkit.learning.shared_hyperparameters import SharedHyperparameters
from continuumkit.learning.sparse_gp import GPState
from continuumkit.learning.update_plan import PendingSamples
from continuumkit.savefile import check_version, read_npz, write_npz

__all__ = ["FORMAT_VERSION", "load_model", "save_model"]

# 2: the samples waiting for their expert's update (max_batch_updates); 3: mode="shared"'s
# reservoir and hyperparameters; 4: the global expert's inducing inputs (global_expert); 5: the
# defaults became mode="shared" with global_expert="auto" (params may hold "auto"); 6:
# aggregation, max_experts and max_batch_updates may hold "auto" (the shared mode's fusion and
# capacity), and the global expert's affine mean has a ridge (meta['shared']['affine_ridge'])
FORMAT_VERSION = 6
_READABLE = (1, 2, 3, 4, 5, 6)
#: what a parameter absent from an older file meant when it was written (then the defaults)
_OLD_DEFAULTS = {
    "mode": "published",
    "global_expert": False,
    "global_mean": "zero",
    "max_experts": None,
    "max_batch_updates": None,
    "aggregation": "gpoe",
}
_FORMAT = "ogpoe"
_STATE_FIELDS = ("inducing_inputs", "lengthscale", "variance", "noise_variance", "q_mu", "q_cov")


def saved_params(model) -> dict:
    """The model's parameters as a file stores them: flat, the options under their former names
    (which older files share), arrays as lists."""
    scale = given_scale(model.input_scale, model.standardize)
    return {
        "num_inducing": model.num_inducing,
        "cluster_size": model.cluster_size,
        "aggregation": model.aggregation,
        "lengthscale_bound": model.lengthscale_bound,
        "standardize": model.standardize,
        "max_experts": model.max_experts,
        "distance": model.distance,
        "max_iter": model.max_iter,
        "min_noise_variance": model.min_noise_variance,
        "min_signal_variance": model.min_signal_variance,
        "inducing_refresh": np.atleast_1d(model.inducing_refresh).tolist(),
        "seed": model.seed,
        "forgetting": model.forgetting,
        "input_scale": None if scale is None else [a.tolist() for a in scale],
        "max_batch_updates": model.max_batch_updates,
        "mode": model.mode,
        "reservoir_size": model.reservoir_size,
        "global_expert": AUTO if is_auto(model.global_expert) else bool(model.global_expert),
        "global_mean": model.global_mean,
        "shared_starts": model.shared_starts,
        "shared_refit_growth": model.shared_refit_growth,
    }


def save_model(model, path) -> Path:
    """The body of `OGPoE.save`."""
    if not model.is_fitted:
        raise RuntimeError("OGPoE is not fitted yet: nothing to save")
    arrays = {
        f"expert_{f}": np.stack([np.asarray(getattr(e, f)) for e in model.experts_])
        for f in (*_STATE_FIELDS, "kzz", "jitter", "lower_bound", "n_seen")
    }
    meta = {
        "format_version": FORMAT_VERSION,
        "params": saved_params(model),
        "has_mean_function": model.mean_function is not None,
        "squeeze": bool(model._squeeze),
        "n_batches": model.n_batches_,
        "history": model.history_,
        "rng": model._rng.bit_generator.state,
        "shared": None if model._shared is None else model._shared.meta(),
    }
    shared = {} if model._shared is None else model._shared.arrays()
    pending_experts, pending_X, pending_R = model._pending.arrays(
        model.n_features_in_, model.n_outputs_
    )
    return write_npz(
        path,
        _FORMAT,
        FORMAT_VERSION,
        meta=np.array(json.dumps(meta, default=_json_default)),
        pending_experts=pending_experts,
        pending_X=pending_X,
        pending_R=pending_R,
        x_mean=model.x_mean_,
        x_scale=model.x_scale_,
        y_mean=model.y_mean_,
        y_scale=model.y_scale_,
        centers=model._dp.cluster_centers_,
        counts=model._dp.counts_,
        **shared,
        **arrays,
    )


def load_model(cls, path, mean_function=None):
    """The body of `OGPoE.load` (``cls``: the class to build)."""
    with read_npz(path) as f:
        if "format_version" in f:  # files written before the header entries carry only meta's
            top = int(f.array("format_version", (), dtype="int"))
            f.header(_FORMAT, top if top in _READABLE else FORMAT_VERSION)
        try:
            meta = json.loads(str(f.array("meta", (), dtype="str")))
        except json.JSONDecodeError as exc:
            raise f.fail(f"entry 'meta' is not valid JSON ({exc})") from None
        if not isinstance(meta, dict):
            raise f.fail("entry 'meta' must be a JSON object")
        version = meta.get("format_version")
        check_version(f.path, version, version if version in _READABLE else FORMAT_VERSION)
        for key, kind in (("params", dict), ("history", dict), ("rng", dict)):
            if not isinstance(meta.get(key), kind):
                raise f.fail(f"meta[{key!r}] is missing or not a {kind.__name__}")
        for key in ("has_mean_function", "squeeze"):
            if not isinstance(meta.get(key), bool):
                raise f.fail(f"meta[{key!r}] must be true or false")
        n_batches = meta.get("n_batches")
        if isinstance(n_batches, bool) or not isinstance(n_batches, int) or n_batches < 1:
            raise f.fail(f"meta['n_batches'] must be an integer >= 1, got {n_batches!r}")
        if meta["has_mean_function"] and mean_function is None:
            raise ValueError(
                f"{f.path} was saved with a mean_function; pass the same one to load()"
            )
        params = dict(meta["params"])
        if version < 6:
            for key, value in _OLD_DEFAULTS.items():
                params.setdefault(key, value)
        try:
            model = cls._from_params(params, mean_function)
            model._check_params()
        except (TypeError, ValueError) as exc:
            raise f.fail(f"meta['params'] is invalid: {exc}") from None

        q_mu = f.array("expert_q_mu", (None, None, None))
        K, M, p = q_mu.shape
        Z = f.array("expert_inducing_inputs", (K, M, None))
        D = Z.shape[2]
        if K < 1 or M < 1 or p < 1 or D < 1:
            raise f.fail(
                f"an OGPoE needs at least one expert, inducing input, input and "
                f"output; got K={K}, M={M}, D={D}, p={p}"
            )
        arrays = {
            "x_mean": f.array("x_mean", (D,)),
            "x_scale": f.array("x_scale", (D,), positive=True),
            "y_mean": f.array("y_mean", (p,)),
            "y_scale": f.array("y_scale", (p,), positive=True),
            "centers": f.array("centers", (K, D)),
            "counts": f.array("counts", (K,), dtype="int", nonnegative=True),
            "lengthscale": f.array("expert_lengthscale", (K, D), positive=True),
            "variance": f.array("expert_variance", (K,), positive=True),
            "noise_variance": f.array("expert_noise_variance", (K,), positive=True),
            "q_cov": f.array("expert_q_cov", (K, M, M)),
            "kzz": f.array("expert_kzz", (K, M, M)),
            "jitter": f.array("expert_jitter", (K,), nonnegative=True),
            "lower_bound": f.array("expert_lower_bound", (K,), finite=False),
            "n_seen": f.array("expert_n_seen", (K,), dtype="int", nonnegative=True),
        }
        f_pending = None
        if version >= 2:
            experts = f.array("pending_experts", (None,), dtype="int")
            f_pending = {
                "experts": experts,
                "X": f.array("pending_X", (experts.size, D)),
                "R": f.array("pending_R", (experts.size, p)),
            }
        f_shared = None
        if model.mode == "shared":
            sm = meta.get("shared") if version >= 3 else None
            if not isinstance(sm, dict) or not isinstance(sm.get("rng"), dict):
                raise f.fail("a mode='shared' model needs meta['shared'] (format 3)")
            try:
                n_seen, next_fit = int(sm["n_seen"]), int(sm["next_fit"])
                sv, sn = float(sm["variance"]), float(sm["noise_variance"])
                # files written before format 6 fitted the affine mean without a ridge
                ridge = float(sm.get("affine_ridge", 0.0))
            except (KeyError, TypeError, ValueError) as exc:
                raise f.fail(f"meta['shared'] is incomplete or not numeric ({exc})") from None
            if n_seen < 1 or next_fit <= n_seen or not (sv > 0 and sn > 0):
                raise f.fail("meta['shared'] holds out-of-range counts or variances")
            if not (np.isfinite(ridge) and ridge >= 0):
                raise f.fail(f"meta['shared']['affine_ridge'] must be >= 0, got {ridge}")
            sX = f.array("shared_X", (None, D))
            if not 1 <= sX.shape[0] <= model.reservoir_size:
                raise f.fail(f"entry 'shared_X' must hold 1..{model.reservoir_size} samples")
            f_shared = {
                "meta": sm,
                "X": sX,
                "R": f.array("shared_R", (sX.shape[0], p)),
                "lengthscale": f.array("shared_lengthscale", (D,), positive=True),
                "Z": None,
                "affine_ridge": ridge,
            }
            if "shared_Z" in f:
                f_shared["Z"] = f.array("shared_Z", (None, D))
                if not 1 <= f_shared["Z"].shape[0] <= model.num_inducing:
                    raise f.fail(f"entry 'shared_Z' must hold 1..{model.num_inducing} inputs")
            elif model._global_on:
                raise f.fail("a global_expert model needs entry 'shared_Z' (format 4)")
    for key in ("q_cov", "kzz"):
        a = arrays[key]
        if not np.allclose(a, np.swapaxes(a, -1, -2), rtol=1e-8, atol=1e-12):
            raise ValueError(f"{f.path}: entry 'expert_{key}' must be symmetric")
    model.x_mean_, model.x_scale_ = arrays["x_mean"], arrays["x_scale"]
    model.y_mean_, model.y_scale_ = arrays["y_mean"], arrays["y_scale"]
    model._dp = DPMeans(model.cluster_size, model.distance, model._max_experts)
    model._dp.cluster_centers_, model._dp.counts_ = arrays["centers"], arrays["counts"]
    model.experts_ = [
        GPState(
            inducing_inputs=Z[i],
            lengthscale=arrays["lengthscale"][i],
            variance=float(arrays["variance"][i]),
            noise_variance=float(arrays["noise_variance"][i]),
            q_mu=q_mu[i],
            q_cov=arrays["q_cov"][i],
            kzz=arrays["kzz"][i],
            jitter=float(arrays["jitter"][i]),
            lower_bound=float(arrays["lower_bound"][i]),
            n_seen=int(arrays["n_seen"][i]),
        )
        for i in range(K)
    ]
    model.n_features_in_, model.n_outputs_ = D, p
    model._squeeze = meta["squeeze"]
    if model._squeeze and p != 1:
        raise ValueError(f"{f.path}: meta['squeeze'] is set for a model with {p} outputs")
    model.n_batches_ = n_batches
    model.history_ = meta["history"]
    model._rng = np.random.default_rng()
    try:
        model._rng.bit_generator.state = meta["rng"]
    except (TypeError, ValueError, KeyError) as exc:
        raise ValueError(f"{f.path}: meta['rng'] is not a valid generator state ({exc})") from None
    model._stack = None
    model._pending = PendingSamples(model.num_inducing)
    if version >= 2:
        experts = f_pending["experts"]
        if experts.size and (experts.min() < 0 or experts.max() >= K):
            raise ValueError(f"{f.path}: entry 'pending_experts' names experts outside 0..{K - 1}")
        model._pending = PendingSamples.from_arrays(
            model.num_inducing, experts, f_pending["X"], f_pending["R"]
        )
    model._shared = None
    if f_shared is not None:
        try:
            model._shared = SharedHyperparameters.restore(
                model.reservoir_size,
                model.num_inducing,
                model.max_iter,
                f_shared["meta"],
                f_shared["X"],
                f_shared["R"],
                f_shared["lengthscale"],
                f_shared["Z"],
                model.shared_starts,
                model.shared_refit_growth,
                f_shared["affine_ridge"],
            )
        except (TypeError, ValueError, KeyError) as exc:
            raise ValueError(f"{f.path}: meta['shared']['rng'] is not valid ({exc})") from None
    # the global expert is a function of the saved reservoir, hyperparameters and Z
    model._global = global_posterior(model) if model._global_on else None
    return model


def _json_default(o):
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if hasattr(o, "__dataclass_fields__"):
        return asdict(o)
    raise TypeError(f"cannot serialise {type(o).__name__}")
