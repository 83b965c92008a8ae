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
    rows = json.loads(out.read_text())
    assert rows and all(r["value"] > 0 for r in rows)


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
