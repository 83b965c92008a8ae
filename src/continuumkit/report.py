"""Results -> ``report.md`` + self-contained ``report.html`` + ``results.json``.

One section per experiment with the comparison table (published, measured, ratio, pass/fail),
its extra tables, notes and figures. Figures are written as PNG files next to ``report.md`` and
embedded as base64 in ``report.html`` so the HTML file stands alone.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import json
import math
import platform
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from continuumkit.experiments.claims import check_claims
from continuumkit.result import ComparisonRow, Result

__all__ = ["SOURCE", "Failure", "format_value", "verdict", "write_report"]

#: the methods' source, cited once at the top of every report
SOURCE = (
    "Watson, doctoral dissertation on continuum robots in unknown, constrained environments, "
    "University of California San Diego, 2023 (its full title is not yet recorded in this "
    "project: see CITATION.cff). Chapter 2: online Jacobian corrections and permanent-magnet "
    "tip localization (RA-L 2021); chapter 3: OGPoE, online learning with sparse GP experts "
    "(RA-L 2022); chapter 4: cable-driven dynamics, a high-gain observer and disturbance "
    "rejection; chapter 5: segmentation with a kinematic prior (ICRA 2023). Published numbers "
    "are the reference column of this report, never an input to a computation."
)

_QUICK_NOTE = {
    True: "This is a quick run: each experiment is shortened (fewer samples, frames, runs or "
    "targets; its notes say how) so that the whole job takes minutes, but long enough to show "
    "the effect the source claims; its numbers may differ from the published ones.",
    False: "This is a full run: each experiment follows the source's protocol (number of "
    "samples, frames, runs and targets).",
}


@dataclass(frozen=True)
class Failure:
    """An experiment that raised: its name, the one-line error and where the traceback is."""

    name: str
    error: str
    log_path: str


def format_value(x: Any) -> str:
    """A table value to four significant figures (whole numbers from 1,000 up, scientific
    below 1e-3 and from 1e6): what a simulation run's figures mean, not their last digits;
    ``results.json`` keeps them in full."""
    if x is None:
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        if not math.isfinite(x):
            return str(x)
        if x != 0 and (abs(x) < 1e-3 or abs(x) >= 1e6):
            return f"{x:.3e}"
        if abs(x) >= 1000:
            return f"{x:.0f}"
        return f"{x:.4g}"
    try:
        return format_value(float(x))
    except (TypeError, ValueError):
        return str(x)


def format_ratio(x: float | None) -> str:
    """A measured / published ratio to three significant figures."""
    if x is None or not math.isfinite(x):
        return format_value(x)
    return f"{x:.3g}"


def format_seconds(x: float) -> str:
    """A wall time to 0.1 s."""
    return f"{x:.1f}" if math.isfinite(x) else str(x)


def verdict(row: ComparisonRow) -> str:
    if row.passed is None:
        return "—"
    return "pass" if row.passed else "FAIL"


_HEADER = ["metric", "published", "measured", "ratio", "rule", "verdict", "source"]


def _rule(row: ComparisonRow) -> str:
    if row.published is None:
        return ""
    sign = {"lower": "<=", "higher": ">=", "match": "=="}[row.direction]
    return f"{sign} (tol {row.tolerance:g})"


def _comparison_cells(row: ComparisonRow) -> list[str]:
    return [
        row.key,
        format_value(row.published),
        format_value(row.measured),
        format_ratio(row.ratio),
        _rule(row),
        verdict(row),
        row.source,
    ]


def _md_table(header: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(c.replace("|", "\\|") for c in r) + " |" for r in rows]
    return "\n".join(out)


def _html_table(header: list[str], rows: list[list[str]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join(
        "<tr>"
        + "".join(
            f'<td class="{"fail" if c == "FAIL" else "pass" if c == "pass" else ""}">'
            f"{html.escape(c)}</td>"
            for c in r
        )
        + "</tr>"
        for r in rows
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _extra_table(rows: list[dict[str, Any]]) -> tuple[list[str], list[list[str]]]:
    header: list[str] = []
    for r in rows:
        header += [k for k in r if k not in header]
    return header, [[format_value(r.get(k)) for k in header] for r in rows]


def _summary_rows(items: list[Result | Failure]) -> list[list[str]]:
    rows = []
    for it in items:
        if isinstance(it, Failure):
            rows.append([it.name, "FAILED", "—", "—", "—", it.error])
            continue
        cmp = [r for r in it.comparison() if r.passed is not None]
        passed = sum(r.passed for r in cmp)
        claims = [c for c in check_claims(it.name, it.metrics) if c.held is not None]
        held = f"{sum(c.held for c in claims)}/{len(claims)}" if claims else "—"
        rows.append(
            [
                it.name,
                "ok",
                f"{passed}/{len(cmp)}",
                held,
                format_seconds(it.wall_time_s),
                it.description,
            ]
        )
    return rows


_CSS = """
body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:0.6em 0 1.2em}
th,td{border:1px solid #ccc;padding:3px 8px;font-size:0.9em;text-align:left}
th{background:#f2f2f2} td.fail{background:#fdd;font-weight:bold} td.pass{background:#dfd}
span.fail{background:#fdd;font-weight:bold} span.pass{background:#dfd}
img{max-width:100%;border:1px solid #eee} pre{background:#f7f7f7;padding:0.6em;white-space:pre-wrap}
"""


def summary_figure(items: list[Result | Failure]) -> bytes | None:
    """Every compared value as measured / published on a log axis, one row per metric, the pass
    band of its rule shaded (lower-is-better: up to 1 + tol; higher: from 1 - tol; matched:
    within +-tol) and the point green when it passes. None when nothing has a published value."""
    rows = [
        (f"{it.name}: {r.key}", r)
        for it in items
        if not isinstance(it, Failure)
        for r in it.comparison()
        if r.ratio is not None and r.ratio > 0 and math.isfinite(r.ratio)
    ]
    if not rows:
        return None
    from continuumkit import plotting
    from continuumkit.result import figure_png

    ratios = [r.ratio for _, r in rows]
    lo = min(min(ratios), 0.5) / 1.5
    hi = max(max(ratios), 2.0) * 1.5
    fig, ax = plotting.subplots(figsize=(8.5, 0.22 * len(rows) + 1.2))
    for i, (_, r) in enumerate(rows):
        band = {
            "lower": (lo, 1 + r.tolerance),
            "higher": (max(1 - r.tolerance, lo), hi),
            "match": (1 - r.tolerance, 1 + r.tolerance),
        }[r.direction]
        ax.fill_betweenx([i - 0.4, i + 0.4], *band, color="#dfd", lw=0)
        ax.plot(r.ratio, i, "o", color="tab:green" if r.passed else "tab:red", ms=4)
    ax.axvline(1.0, color="0.4", lw=0.8)
    ax.set_xscale("log")
    ax.set_xlim(lo, hi)
    ax.set_yticks(range(len(rows)), [label for label, _ in rows], fontsize=6)
    ax.invert_yaxis()
    ax.set_xlabel("measured / published (pass band shaded)")
    fig.tight_layout()
    return figure_png(fig, dpi=100)


def _across_seeds(across: dict[str, list[Result | Failure]]):
    """Rows of the multi-seed tables: every compared metric as mean +- sd over the seeds that
    ran, and every claim as the number of seeds that upheld it."""
    metric_rows, claim_rows = [], []
    for name, runs in across.items():
        ok = [r for r in runs if not isinstance(r, Failure)]
        if not ok:
            metric_rows.append([name, "—", "—", f"all {len(runs)} seeds failed", "0"])
            continue
        for key, published in ok[0].published.items():
            values = [r.metrics[key] for r in ok if key in r.metrics]
            m = sum(values) / len(values)
            sd = math.sqrt(sum((v - m) ** 2 for v in values) / len(values))
            metric_rows.append(
                [name, key, format_value(published), f"{m:.4g} +- {sd:.2g}", str(len(values))]
            )
        texts: dict[str, list[bool]] = {}
        for r in ok:
            for c in check_claims(name, r.metrics):
                if c.held is not None:
                    texts.setdefault(c.text, []).append(c.held)
        for text, held in texts.items():
            claim_rows.append([name, text, f"{sum(held)}/{len(held)}"])
    return metric_rows, claim_rows


def write_report(
    items: list[Result | Failure],
    out_dir: str | Path,
    title: str = "continuumkit report",
    across_seeds: dict[str, list[Result | Failure]] | None = None,
) -> dict[str, Path]:
    """Write ``report.md``, ``report.html``, ``results.json`` and ``figures/*.png`` to out_dir.

    ``items`` are one run per experiment (shown in full); ``across_seeds`` (experiment name ->
    its runs, one per seed) adds tables of mean +- sd over the seeds and of the seeds that
    upheld each claim.

    Returns:
        The paths written, by kind (``"md"``, ``"html"``, ``"json"``).
    """
    out = Path(out_dir)
    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    env = f"Python {platform.python_version()} on {platform.machine()}"

    md = [f"# {title}", "", f"Generated {stamp}; {env}.", "", f"Source: {SOURCE}", ""]
    modes = {it.quick for it in items if isinstance(it, Result)}
    mode_note = ""
    if len(modes) == 1:
        mode_note = _QUICK_NOTE[modes.pop()]
    elif modes:
        mode_note = "Quick and full runs are mixed in this report (see each section's header)."
    if mode_note:
        md += [mode_note, ""]
    summary_header = ["experiment", "status", "passed", "claims held", "wall time [s]", "what"]
    md += ["## Summary", "", _md_table(summary_header, _summary_rows(items)), ""]
    hp = [f"<h1>{html.escape(title)}</h1><p>Generated {stamp}; {html.escape(env)}.</p>"]
    hp += [f"<p>Source: {html.escape(SOURCE)}</p><p>{html.escape(mode_note)}</p>"]
    hp += ["<h2>Summary</h2>", _html_table(summary_header, _summary_rows(items))]
    rule_note = (
        "Verdicts compare each measured value with the published one: lower-is-better metrics "
        "pass when measured <= published (1 + tol), higher-is-better when measured >= "
        "published (1 - tol), matched values when |measured - published| <= tol |published|."
    )
    claim_note = (
        "Claims are the effects each chapter reports, checked on this run's metrics in words "
        "('well below' is less than half, 'far above' at least 1.5 times); a quick run is "
        "expected to uphold them even where its numbers differ from the published ones."
    )
    png = summary_figure(items)
    if png is not None:
        (fig_dir / "summary.png").write_bytes(png)
        b64 = base64.b64encode(png).decode("ascii")
        md += ["![measured / published](figures/summary.png)", ""]
        hp += [f"<figure><img alt='summary' src='data:image/png;base64,{b64}'></figure>"]
    md += [rule_note, "", claim_note, "", "### Published claims", ""]
    hp += [f"<p>{html.escape(rule_note)}</p><p>{html.escape(claim_note)}</p>"]
    hp += ["<h3>Published claims</h3><ul>"]
    for it in items:
        if isinstance(it, Failure):
            continue
        for c in check_claims(it.name, it.metrics):
            mark = {True: "held", False: "NOT held", None: "not measured"}[c.held]
            md.append(f"- **{it.name}**: {c.text}: {mark} ({c.evidence})")
            css = {True: "pass", False: "fail", None: ""}[c.held]
            hp.append(
                f"<li><b>{html.escape(it.name)}</b>: {html.escape(c.text)}: "
                f"<span class='{css}'>{mark}</span> ({html.escape(c.evidence)})</li>"
            )
    md.append("")
    hp.append("</ul>")
    if across_seeds:
        n_seeds = max(len(v) for v in across_seeds.values())
        metric_rows, claim_rows = _across_seeds(across_seeds)
        head = f"Across {n_seeds} seeds (the sections below show the first seed's run)"
        m_header = ["experiment", "metric", "published", "mean +- sd", "seeds"]
        c_header = ["experiment", "claim", "seeds upholding it"]
        md += [f"### {head}", "", _md_table(m_header, metric_rows), ""]
        hp += [f"<h3>{html.escape(head)}</h3>", _html_table(m_header, metric_rows)]
        if claim_rows:
            md += [_md_table(c_header, claim_rows), ""]
            hp += [_html_table(c_header, claim_rows)]

    for it in items:
        md += [f"## {it.name}", ""]
        hp += [f"<h2>{html.escape(it.name)}</h2>"]
        if isinstance(it, Failure):
            msg = f"**FAILED**: {it.error} (traceback in `{it.log_path}`)"
            md += [msg, ""]
            hp += [
                f"<p><b>FAILED</b>: {html.escape(it.error)} "
                f"(traceback in <code>{html.escape(it.log_path)}</code>)</p>"
            ]
            continue
        run = f"{it.description}. Seed {it.seed}, {'quick' if it.quick else 'full'} run, "
        run += f"{format_seconds(it.wall_time_s)} s."
        md += [run, ""]
        hp += [f"<p>{html.escape(run)}</p>"]
        rows = [_comparison_cells(r) for r in it.comparison()]
        md += [_md_table(_HEADER, rows), ""]
        hp += [_html_table(_HEADER, rows)]
        for table_title, table in it.tables.items():
            header, cells = _extra_table(table)
            md += [f"**{table_title}**", "", _md_table(header, cells), ""]
            hp += [f"<h3>{html.escape(table_title)}</h3>", _html_table(header, cells)]
        if it.notes:
            md += [it.notes, ""]
            hp += [f"<p>{html.escape(it.notes)}</p>"]
        for fig_name, png in it.figures.items():
            path = fig_dir / f"{it.name}-{fig_name}.png"
            path.write_bytes(png)
            md += [f"![{it.name} {fig_name}](figures/{path.name})", ""]
            b64 = base64.b64encode(png).decode("ascii")
            hp += [
                f"<figure><img alt='{html.escape(fig_name)}' src='data:image/png;base64,{b64}'>"
                f"<figcaption>{html.escape(fig_name)}</figcaption></figure>"
            ]

    paths = {"md": out / "report.md", "html": out / "report.html", "json": out / "results.json"}
    paths["md"].write_text("\n".join(md), encoding="utf-8")
    page = "".join(hp)
    paths["html"].write_text(
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
        f"<style>{_CSS}</style></head><body>{page}</body></html>",
        encoding="utf-8",
    )

    def record(it):
        if isinstance(it, Failure):
            return {"name": it.name, "failed": True, "error": it.error, "log": it.log_path}
        return it.to_dict()

    records = [record(it) for it in items]
    if across_seeds:
        records = {
            "runs": records,
            "across_seeds": {n: [record(r) for r in runs] for n, runs in across_seeds.items()},
        }
    paths["json"].write_text(json.dumps(records, indent=2, default=_json_default), encoding="utf-8")
    return paths


def _json_default(x: Any):
    try:
        return float(x)
    except (TypeError, ValueError):
        return str(x)
