"""docs/benchmarks.md is generated from the --json runs in docs/bench/, never edited by hand."""

import json
from pathlib import Path

import pytest

from continuumkit.bench.page import read_run, render

ROOT = Path(__file__).resolve().parents[1]


def _run(date, value, quick=False):
    return {
        "date": date,
        "quick": quick,
        "only": None,
        "machine": {
            "cpu": "Test CPU",
            "vector_instructions": "AVX2",
            "cores": 2,
            "pinned_cores": 1,
            "python": "3.11",
            "system": "Linux",
            "versions": {"numpy": "2.0"},
        },
        "results": [
            {
                "name": "solve | warm",
                "value": value,
                "unit": "ms",
                "target": 0.15,
                "higher_is_better": False,
                "meets_target": value <= 0.15,
                "compile_s": None,
                "baseline": None,
                "baseline_value": None,
                "speedup": None,
                "notes": "",
            }
        ],
    }


def test_the_newest_run_gives_the_table_and_every_run_is_listed(tmp_path):
    for name, run in (
        ("a.json", _run("2026-12-01 10:00 UTC", 0.2)),
        ("b.json", _run("2026-12-20 10:00 UTC", 0.1)),
    ):
        (tmp_path / name).write_text(json.dumps(run))
    # an older file: a bare list of results, no machine
    (tmp_path / "old.json").write_text(json.dumps(_run(None, 0.3)["results"]))
    page = render([read_run(p) for p in sorted(tmp_path.glob("*.json"))])
    latest = page.split("## Every run")[0]
    assert "2026-12-20 10:00 UTC" in latest and "| 0.1 |" in latest and "| 0.2 |" not in latest
    assert "solve \\| warm" in latest  # a | in a name does not break the table
    assert page.count("`a.json`") == 1 and "`old.json`" in page and "machine not recorded" in page
    assert "1 of 1" in page and "0 of 1" in page


def test_bad_files_are_named(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match=r"bad\.json"):
        read_run(bad)
    bad.write_text(json.dumps({"results": 3}))
    with pytest.raises(ValueError, match="results"):
        read_run(bad)
    with pytest.raises(ValueError, match="runs"):
        render([])


def test_the_docs_page_is_the_rendering_of_the_stored_runs():
    runs = sorted((ROOT / "docs" / "bench").glob("*.json"))
    assert runs, "docs/bench/ holds no benchmark run"
    page = (ROOT / "docs" / "benchmarks.md").read_text()
    assert page == render([read_run(p) for p in runs]), (
        "docs/benchmarks.md differs from its runs: regenerate it with "
        "python -m continuumkit.bench.page docs/bench/*.json --out docs/benchmarks.md"
    )
