import json

import pytest

from continuumkit import experiments
from continuumkit.cli import main
from continuumkit.experiments import catalog, registry


def test_list(capsys):
    assert main(["list"]) == 0
    assert "cc-fixture" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "no-such-experiment"],
        ["run"],
        ["reproduce", "--only", "zzz*"],
        ["reproduce", "--workers", "0"],
        ["reproduce", "--workers", "2", "--scheduler", "tcp://x:1"],
        ["reproduce", "--bogus"],
        ["frobnicate"],
        ["run", "cc-fixture", "--seed", "-3"],
        ["reproduce", "--only", "cc-*", "--seeds", "5-2"],
        ["reproduce", "--only", "cc-*", "--seeds", "a,b"],
    ],
)
def test_bad_arguments_exit_2_with_one_line(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("continuumkit: error:") and "\n" not in err


def test_run_writes_a_report(tmp_path, capsys):
    assert main(["run", "cc-fixture", "--quick", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "report.md").exists() and (tmp_path / "report.html").exists()
    assert "tip_x_m" in capsys.readouterr().out


def test_reproduce_in_process_reports_failures_and_keeps_going(tmp_path, monkeypatch):
    def boom(quick, seed, progress):
        raise RuntimeError("deliberate failure")

    monkeypatch.setitem(catalog.CATALOG, "zz-boom", catalog.Entry("zz-boom", "none", "fails"))
    monkeypatch.setitem(
        registry._REGISTRY, "zz-boom", registry.Experiment("zz-boom", "fails", boom)
    )
    only = "[cz][cz]-*"  # cc-fixture and zz-boom
    code = main(["reproduce", "--quick", "--workers", "1", "--only", only, "--out", str(tmp_path)])
    assert code == 1
    md = (tmp_path / "report.md").read_text()
    assert "## cc-fixture" in md and "## zz-boom" in md and "deliberate failure" in md
    assert "RuntimeError" in (tmp_path / "logs" / "zz-boom.log").read_text()


def test_reproduce_with_a_process_pool(tmp_path):
    code = main(
        ["reproduce", "--quick", "--workers", "2", "--only", "cc-*", "--out", str(tmp_path)]
    )
    assert code == 0
    records = json.loads((tmp_path / "results.json").read_text())
    assert [r["name"] for r in records] == experiments.select("cc-*")


def test_bench_quick(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "--quick", "--only", "cc-*", "--cores", "0", "--json", str(out)]) == 0
    run = json.loads(out.read_text())
    rows = run["results"]
    assert rows and all(r["value"] > 0 for r in rows)
    assert run["quick"] is True and run["only"] == "cc-*" and run["machine"]["cores"] >= 1
    # the docs page is generated from such files
    from continuumkit.bench.page import main as page_main

    page = tmp_path / "benchmarks.md"
    assert page_main([str(out), "--out", str(page)]) == 0
    text = page.read_text()
    assert rows[0]["name"] in text and run["machine"]["cpu"] in text


def test_warmup_lists_runs_and_rejects_unknown_patterns(capsys):
    assert main(["warmup", "--list"]) == 0
    listed = capsys.readouterr().out.split()
    assert "lib:ctr" in listed and "exp:cc-fixture" in listed
    assert main(["warmup", "--only", "zzz*"]) == 2
    assert main(["warmup", "--only", "lib:online-jacobian"]) == 0
    assert "programs" in capsys.readouterr().err


def test_version(capsys):
    import continuumkit

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"continuumkit {continuumkit.__version__}"


def test_reproduce_over_seeds_streams_runs_and_resumes(tmp_path):
    from continuumkit.experiments.store import RunStore

    argv = ["reproduce", "--quick", "--workers", "1", "--only", "cc-fixture", "--out"]
    assert main([*argv, str(tmp_path), "--seeds", "0-1"]) == 0
    store = RunStore(tmp_path)
    assert {p.name for p in store.folder.iterdir()} == {
        "cc-fixture-seed0-quick.pkl",
        "cc-fixture-seed1-quick.pkl",
    }
    assert "Across 2 seeds" in (tmp_path / "report.md").read_text()
    # mark the stored seed-1 run: a resumed reproduction must report it instead of rerunning
    run = store.load("cc-fixture", 1, quick=True)
    run.metrics["tip_x_m"] = 1.0
    store.save(run)
    assert main([*argv, str(tmp_path), "--seeds", "0-2", "--resume"]) == 0
    across = json.loads((tmp_path / "results.json").read_text())["across_seeds"]["cc-fixture"]
    assert [r["seed"] for r in across] == [0, 1, 2]
    assert across[1]["metrics"]["tip_x_m"] == 1.0  # reused, not rerun
    assert across[2]["metrics"]["tip_x_m"] == across[0]["metrics"]["tip_x_m"]  # newly run
    # a full run is not a quick one: nothing to resume from
    assert store.load("cc-fixture", 0, quick=False) is None
