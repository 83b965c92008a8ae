import json

import continuumkit as ck
from continuumkit.report import Failure, format_ratio, format_seconds, format_value, write_report


def test_report_has_tables_figures_and_failures(tmp_path):
    result = ck.experiments.run("cc-fixture", quick=True)
    failure = Failure("broken", "RuntimeError: boom", str(tmp_path / "logs" / "broken.log"))
    paths = write_report([result, failure], tmp_path)
    md = paths["md"].read_text()
    assert "| tip_x_m | 0.07355 |" in md  # four significant figures
    assert "FAILED" in md and "RuntimeError: boom" in md
    # the source cited once, and what a quick run is
    assert md.count("Source: Watson, doctoral dissertation") == 1
    assert "This is a quick run" in md and "This is a full run" not in md
    assert (tmp_path / "figures" / "cc-fixture-arcs.png").exists()
    assert "figures/cc-fixture-arcs.png" in md
    # the summary figure: every compared value as a ratio to the published one
    assert (tmp_path / "figures" / "summary.png").read_bytes()[:4] == b"\x89PNG"
    assert "figures/summary.png" in md
    page = paths["html"].read_text()
    assert "data:image/png;base64," in page and "<table>" in page
    assert "src='figures/" not in page  # self-contained
    records = json.loads(paths["json"].read_text())
    assert records[0]["metrics"]["tip_x_m"] == result.metrics["tip_x_m"]
    assert records[1]["failed"] is True


def test_format_value():
    assert format_value(None) == "—"
    assert format_value(0.5) == "0.5"
    assert format_value(1.5e-9) == "1.500e-09"
    assert format_value(3) == "3"
    assert format_value(True) == "yes"
    # four significant figures, whole numbers from 1,000 up
    assert format_value(31.18681) == "31.19"
    assert format_value(0.06771234) == "0.06771"
    assert format_value(999.96) == "1000"
    assert format_value(21441.3) == "21441"
    assert format_value(-4.0) == "-4"


def test_claims_are_checked_in_words_and_reported(tmp_path):
    from continuumkit.experiments.claims import CLAIMS, check_claims
    from continuumkit.result import Result

    metrics = {
        "rmse_gpoe": 0.05,
        "rmse_nle": 0.08,
        "rmse_moe": 0.04,  # the MoE wins here: that claim must fail
    }
    checks = check_claims("ogpoe-sinc", metrics)
    assert [c.held for c in checks] == [True, False, None]  # best-expert RMSE not measured
    assert "0.05 against 0.08" in checks[0].evidence
    assert checks[2].evidence == "not measured in this run"
    # every claim's metrics are named by the experiments that exist
    assert set(CLAIMS) <= set(ck.experiments.names())

    paths = write_report([Result(name="ogpoe-sinc", metrics=metrics)], tmp_path)
    md = paths["md"].read_text()
    assert "### Published claims" in md
    assert "GPoE fusion beats the heuristic MoE: NOT held" in md
    assert "| ogpoe-sinc | ok | 0/0 | 1/2 |" in md


def test_ratios_and_wall_times_are_rounded_to_meaningful_digits():
    assert format_ratio(1.234567) == "1.23" and format_ratio(0.0123456) == "0.0123"
    assert format_ratio(None) == "—"
    assert format_seconds(228.94321) == "228.9" and format_seconds(3.0) == "3.0"
