import json

import continuumkit as ck
from continuumkit.report import Failure, format_value, write_report


def test_report_has_tables_figures_and_failures(tmp_path):
    result = ck.experiments.run("cc-fixture", quick=True)
    failure = Failure("broken", "RuntimeError: boom", str(tmp_path / "logs" / "broken.log"))
    paths = write_report([result, failure], tmp_path)
    md = paths["md"].read_text()
    assert "| tip_x_m | 0.07355163 |" in md
    assert "FAILED" in md and "RuntimeError: boom" in md
    assert (tmp_path / "figures" / "cc-fixture-arcs.png").exists()
    assert "figures/cc-fixture-arcs.png" in md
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
