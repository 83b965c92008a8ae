"""The published claims of each experiment, in words, and whether a run upheld them.

The comparison table of a report checks numbers against published numbers; a claim checks the
*effect* a chapter reports (the learned model is well below the analytic one, optimisation
raises the IoU far above the prior's), which is what a quick run is expected to reproduce even
where its numbers differ. Each claim reads only the run's metrics; a claim whose metrics the
run did not produce is "not measured". "Well below" means less than half, "far above" at least
1.5 times.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

__all__ = ["CLAIMS", "Claim", "ClaimCheck", "check_claims"]


@dataclass(frozen=True)
class Claim:
    """One published claim.

    Attributes:
        text: the claim in words.
        keys: the metrics it reads.
        holds: ``holds(*values) -> bool`` on those metrics, in the order of ``keys``.
        evidence: a format string over the keys, e.g. ``"{learned_error_mean_mm:.2f} mm"``.
    """

    text: str
    keys: tuple[str, ...]
    holds: Callable[..., bool]
    evidence: str


@dataclass(frozen=True)
class ClaimCheck:
    """A claim checked on one run: ``held`` is None when the run lacks its metrics."""

    text: str
    held: bool | None
    evidence: str


def _below(a, b):
    return a < b


def _well_below(a, b):
    return a < 0.5 * b


def _far_above(a, b):
    return a >= 1.5 * b


def _lower_pair(better: str, worse: str, text: str, unit=" mm") -> Claim:
    return Claim(
        text, (better, worse), _below, f"{{{better}:.3g}}{unit} against {{{worse}:.3g}}{unit}"
    )


def _ctr_learning(prefix: str, where: str) -> list[Claim]:
    learned, hybrid = f"{prefix}learned_error_mean_mm", f"{prefix}hybrid_error_mean_mm"
    analytic = "analytic_error_mean_mm"
    return [
        Claim(
            f"{where}: the learned model predicts the tip well below the analytic model's error",
            (learned, analytic),
            _well_below,
            f"learned {{{learned}:.2f}} mm, analytic {{{analytic}:.2f}} mm",
        ),
        Claim(
            f"{where}: the hybrid model (analytic + learned residual) is well below the analytic",
            (hybrid, analytic),
            _well_below,
            f"hybrid {{{hybrid}:.2f}} mm, analytic {{{analytic}:.2f}} mm",
        ),
    ]


def _reaching(kind: str) -> list[Claim]:
    c, u, b = (f"{k}_total_error_mean_mm" for k in ("corrected", "uncorrected", "broyden"))
    return [
        _lower_pair(c, u, f"{kind}: the corrected Jacobian beats the uncorrected initial one"),
        _lower_pair(c, b, f"{kind}: the corrected Jacobian beats Broyden's update"),
    ]


def _segmentation() -> list[Claim]:
    out = []
    for data in ("orthogonal", "endoscopic", "orthogonal-occluded", "endoscopic-occluded"):
        opt, prior = f"iou_optimised_{data}", f"iou_unoptimised_{data}"
        out.append(
            Claim(
                f"{data}: the optimised IoU is far above the unoptimised prior's",
                (opt, prior),
                _far_above,
                f"IoU {{{opt}:.2f}} from {{{prior}:.2f}}",
            )
        )
    return out


CLAIMS: dict[str, list[Claim]] = {
    "ctr-shapes": [
        Claim(
            "the Cosserat model converges over the whole workspace sampled",
            ("converged_fraction",),
            lambda f: f >= 1.0,
            "{converged_fraction:.3f} of the configurations converged",
        )
    ],
    "cable-step": [
        _lower_pair(
            "dynamic_mean_error_mm",
            "kinetostatic_mean_error_mm",
            "the dynamic model follows the step responses better than the kineto-static one",
        ),
        _lower_pair(
            "dynamic_lead_s",
            "kinetostatic_lead_s",
            "the kineto-static model runs ahead of the robot, the dynamic model much less",
            unit=" s",
        ),
    ],
    "cable-disturbance": [
        Claim(
            "observer-based integral control roughly halves the payload error (published -58 %)",
            ("mean_with_gp_mm", "mean_without_mm"),
            lambda w, wo: w <= 0.6 * wo,
            "{mean_without_mm:.1f} -> {mean_with_gp_mm:.1f} mm",
        ),
        _lower_pair(
            "mean_with_gp_mm",
            "mean_without_mm",
            "compensation reduces the payload error at all",
        ),
    ],
    "growing-spiral": [
        *_reaching("spiral"),
        _lower_pair(
            "noisy_corrected_total_error_mean_mm",
            "noisy_broyden_total_error_mean_mm",
            "spiral with noisy feedback: the corrected Jacobian beats Broyden's update",
        ),
    ],
    "growing-reach-free": _reaching("reaching in free space"),
    "growing-reach-channel": _reaching("reaching in the channel"),
    "ogpoe-sinc": [
        _lower_pair("rmse_gpoe", "rmse_nle", "GPoE fusion beats the nearest expert", unit=""),
        _lower_pair("rmse_gpoe", "rmse_moe", "GPoE fusion beats the heuristic MoE", unit=""),
        _lower_pair(
            "rmse_gpoe", "rmse_best_expert", "GPoE fusion beats the best single expert", unit=""
        ),
    ],
    "ogpoe-sarcos": [
        Claim(
            "streamed OGPoE is within 10 % of an offline SGPR trained on all the data",
            ("rmse_ratio_ogpoe_to_offline",),
            lambda r: r <= 1.1,
            "RMSE ratio {rmse_ratio_ogpoe_to_offline:.3f}",
        ),
        Claim(
            "predictions run faster than the published 106 Hz",
            ("prediction_rate_hz",),
            lambda r: r >= 106.0,
            "{prediction_rate_hz:.0f} Hz",
        ),
    ],
    "ogpoe-ctr-free": _ctr_learning("", "real-time loop")
    + _ctr_learning("sync_", "deterministic twin"),
    "ogpoe-ctr-obstacle": [
        Claim(
            "the obstacle deflects the tip from the free-space model on the first pass",
            ("analytic_error_mean_pass1_mm", "analytic_error_mean_pass2_mm"),
            lambda p1, p2: p1 > p2,
            "analytic error {analytic_error_mean_pass1_mm:.2f} mm with the wall, "
            "{analytic_error_mean_pass2_mm:.2f} mm without",
        ),
        *_ctr_learning("", "real-time loop"),
        *_ctr_learning("sync_", "deterministic twin"),
    ],
    "segmentation-ctr": _segmentation(),
    "ogpoe-trajectories": [
        Claim(
            "OGPoE's nMSE off the training trajectory is within 1.5x the offline SGPR's",
            ("nmse_ratio_ogpoe_to_sgpr",),
            lambda r: r <= 1.5,
            "nMSE ratio {nmse_ratio_ogpoe_to_sgpr:.2f}",
        ),
        Claim(
            "with one shared hyperparameter set (mode='shared', lambda 5) it is within 1.5x",
            ("nmse_ratio_ogpoe_shared_l5_to_sgpr",),
            lambda r: r <= 1.5,
            "nMSE ratio {nmse_ratio_ogpoe_shared_l5_to_sgpr:.2f} "
            "(lambda 3.5: {nmse_ratio_ogpoe_shared_to_sgpr:.2f})",
        ),
        Claim(
            "with the reservoir's global expert as well (global_expert=True) it is within 1.5x",
            ("nmse_ratio_ogpoe_shared_global_to_sgpr",),
            lambda r: r <= 1.5,
            "nMSE ratio {nmse_ratio_ogpoe_shared_global_to_sgpr:.2f}",
        ),
        Claim(
            "with an affine prior mean for the global expert (global_mean='linear') it is "
            "within 1.5x",
            ("nmse_ratio_ogpoe_shared_global_linear_to_sgpr",),
            lambda r: r <= 1.5,
            "nMSE ratio {nmse_ratio_ogpoe_shared_global_linear_to_sgpr:.2f}",
        ),
        Claim(
            "with three starts per shared refit on a 1,500-sample reservoir refitted every 1.41x "
            "it is within 1.5x",
            ("nmse_ratio_ogpoe_shared_refits_to_sgpr",),
            lambda r: r <= 1.5,
            "nMSE ratio {nmse_ratio_ogpoe_shared_refits_to_sgpr:.2f}",
        ),
        Claim(
            "with the library's defaults (mode='shared' with the linear-mean global expert, "
            "lambda 3.5) it is within 1.5x",
            ("nmse_ratio_ogpoe_defaults_to_sgpr",),
            lambda r: r <= 1.5,
            "nMSE ratio {nmse_ratio_ogpoe_defaults_to_sgpr:.2f} "
            "(published method: {nmse_ratio_ogpoe_to_sgpr:.2f})",
        ),
        Claim(
            "on the CTR tip stream the shared mode is within 1.5x",
            ("nmse_ratio_ctr_ogpoe_shared_to_sgpr",),
            lambda r: r <= 1.5,
            "nMSE ratio {nmse_ratio_ctr_ogpoe_shared_to_sgpr:.2f} "
            "(published settings: {nmse_ratio_ctr_ogpoe_to_sgpr:.1f})",
        ),
        Claim(
            "on the CTR tip stream the shared mode with the global expert is within 1.5x",
            ("nmse_ratio_ctr_ogpoe_shared_global_to_sgpr",),
            lambda r: r <= 1.5,
            "nMSE ratio {nmse_ratio_ctr_ogpoe_shared_global_to_sgpr:.2f}",
        ),
        Claim(
            "on the CTR tip stream the library's defaults (given the stream's input scale) are "
            "within 1.5x",
            ("nmse_ratio_ctr_ogpoe_defaults_to_sgpr",),
            lambda r: r <= 1.5,
            "nMSE ratio {nmse_ratio_ctr_ogpoe_defaults_to_sgpr:.2f}",
        ),
    ],
}


def check_claims(name: str, metrics: dict[str, float]) -> list[ClaimCheck]:
    """Check the claims of experiment ``name`` on a run's metrics (none for an unknown name)."""
    out = []
    for claim in CLAIMS.get(name, []):
        if not all(k in metrics for k in claim.keys):
            out.append(ClaimCheck(claim.text, None, "not measured in this run"))
            continue
        values = [metrics[k] for k in claim.keys]
        out.append(
            ClaimCheck(claim.text, bool(claim.holds(*values)), claim.evidence.format(**metrics))
        )
    return out
