"""The ``continuumkit`` command: list, run and reproduce experiments, run the benchmarks.

Bad arguments print a one-line error and exit with status 2. An experiment that raises is
reported as failed (traceback in ``OUT/logs/NAME.log``) and the others still run.
"""

from __future__ import annotations

import json
import os
import sys
import traceback
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
)
from rich.table import Table

from continuumkit import experiments
from continuumkit.report import Failure, format_ratio, format_value, verdict, write_report

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Modeling, estimation and control of continuum robots: experiments and benchmarks.",
)
console = Console(stderr=True)
# piped output (CI logs, files) gets a wide fixed width instead of rich's 80-column default
out_console = Console() if sys.stdout.isatty() else Console(width=160)


def _print_version(value: bool) -> None:
    if value:
        from continuumkit import __version__

        print(f"continuumkit {__version__}")
        raise typer.Exit(0)


@app.callback()
def _main_options(
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_print_version, is_eager=True, help="print the version and exit"
        ),
    ] = False,
) -> None:
    """Modeling, estimation and control of continuum robots: experiments and benchmarks."""


def _progress_bar() -> Progress:
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[message]}"),
        TimeElapsedColumn(),
        console=console,
        transient=False,
    )


def _run_one(name: str, quick: bool, seed: int, log_dir: str, progress=None):
    """Run one experiment; on error write the traceback to a log and return a Failure."""
    try:
        return experiments.run(name, quick=quick, seed=seed, progress=progress)
    except Exception as exc:  # report, never abort the whole reproduction
        Path(log_dir).mkdir(parents=True, exist_ok=True)
        log = Path(log_dir) / f"{name}.log"
        log.write_text(traceback.format_exc(), encoding="utf-8")
        return Failure(name=name, error=f"{type(exc).__name__}: {exc}", log_path=str(log))


def _result_table(result) -> Table:
    table = Table(title=f"{result.name} ({result.wall_time_s:.2f} s)")
    for col in ("metric", "published", "measured", "ratio", "verdict"):
        table.add_column(col)
    for row in result.comparison():
        table.add_row(
            row.key,
            format_value(row.published),
            format_value(row.measured),
            format_ratio(row.ratio),
            verdict(row),
        )
    return table


@app.command("list")
def list_experiments() -> None:
    """List the registered experiments."""
    table = Table(title="experiments")
    table.add_column("name")
    table.add_column("description")
    for name in experiments.names():
        table.add_row(name, experiments.describe(name))
    out_console.print(table)


def _check_name(name: str) -> str:
    if name not in experiments.names():
        raise typer.BadParameter(
            f"unknown experiment {name!r}; 'continuumkit list' shows them", param_hint="NAME"
        )
    return name


@app.command("run")
def run_experiment(
    name: Annotated[str, typer.Argument(help="experiment name (see 'continuumkit list')")],
    quick: Annotated[bool, typer.Option("--quick", help="reduced run, seconds")] = False,
    seed: Annotated[int, typer.Option(min=0, help="random seed")] = 0,
    out: Annotated[Path | None, typer.Option(help="also write a report to this folder")] = None,
) -> None:
    """Run one experiment and print its table."""
    _check_name(name)
    log_dir = str((out or Path(".")) / "logs")
    with _progress_bar() as bar:
        task = bar.add_task(name, total=None, message="")

        def progress(completed, total, message=""):
            bar.update(task, completed=completed, total=total, message=message)

        result = _run_one(name, quick, seed, log_dir, progress)
    if isinstance(result, Failure):
        console.print(f"[red]{name} failed:[/red] {result.error} (traceback in {result.log_path})")
        raise typer.Exit(1)
    out_console.print(_result_table(result))
    if out is not None:
        paths = write_report([result], out, title=f"continuumkit: {name}")
        console.print(f"report written to {paths['md']} and {paths['html']}")


def _run_many(tasks, quick, workers, scheduler, log_dir, store=None):
    """Run (name, seed) tasks in-process (workers == 1), in a local process pool, or on Dask;
    each finished Result goes to ``store`` at once. A Dask worker that dies mid-run has its task
    rescheduled on another worker by the scheduler (up to its allowed failures)."""
    results = {}

    def finished(key, r):
        results[key] = r
        if store is not None and not isinstance(r, Failure):
            store.save(r)

    with _progress_bar() as bar:
        overall = bar.add_task("reproduce", total=len(tasks), message="")
        if scheduler:
            try:
                from dask.distributed import Client, as_completed
            except ImportError:
                raise typer.BadParameter(
                    "needs dask: pip install 'continuumkit[dask]'", param_hint="--scheduler"
                ) from None
            with Client(scheduler) as client:
                futures = {
                    client.submit(_run_one, n, quick, s, log_dir, pure=False, retries=1): (n, s)
                    for n, s in tasks
                }
                for fut in as_completed(futures):
                    key = futures[fut]
                    try:
                        r = fut.result()
                    except Exception as exc:  # lost more often than the scheduler allows
                        r = Failure(key[0], f"{type(exc).__name__}: {exc}", "")
                    finished(key, r)
                    bar.update(overall, advance=1, message=f"{key[0]} seed {key[1]}")
        elif workers == 1:
            for n, s in tasks:
                sub = bar.add_task(n, total=None, message="")

                def progress(completed, total, message="", sub=sub):
                    bar.update(sub, completed=completed, total=total, message=message)

                finished((n, s), _run_one(n, quick, s, log_dir, progress))
                bar.update(sub, visible=False)
                bar.update(overall, advance=1, message=n)
        else:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor, as_completed

            # spawn, not fork: JAX's thread pools do not survive a fork
            ctx = mp.get_context("spawn")
            with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
                futures = {pool.submit(_run_one, n, quick, s, log_dir): (n, s) for n, s in tasks}
                for fut in as_completed(futures):
                    key = futures[fut]
                    try:
                        r = fut.result()
                    except Exception as exc:  # a worker that died
                        r = Failure(key[0], f"{type(exc).__name__}: {exc}", "")
                    finished(key, r)
                    bar.update(overall, advance=1, message=key[0])
    return results


@app.command("reproduce")
def reproduce(
    quick: Annotated[bool, typer.Option("--quick", help="reduced runs, minutes in all")] = False,
    only: Annotated[str | None, typer.Option(help="shell pattern of experiment names")] = None,
    workers: Annotated[
        int | None, typer.Option(min=1, help="local processes (default: one per core)")
    ] = None,
    scheduler: Annotated[
        str | None, typer.Option(help="address of an existing Dask scheduler")
    ] = None,
    seed: Annotated[int, typer.Option(min=0, help="random seed")] = 0,
    seeds: Annotated[
        str | None, typer.Option(help="several seeds, e.g. 0-9 or 0,3,5 (mean +- sd tables)")
    ] = None,
    resume: Annotated[
        bool, typer.Option("--resume", help="reuse the finished runs stored under OUT/runs")
    ] = False,
    out: Annotated[Path, typer.Option(help="folder for the report")] = Path("report"),
) -> None:
    """Run every experiment (or --only PATTERN) and write report.md and report.html.

    Each finished run is stored under OUT/runs at once; --resume skips those already there.
    """
    from continuumkit.experiments.store import RunStore, parse_seeds

    if workers is not None and scheduler is not None:
        raise typer.BadParameter("give --workers or --scheduler, not both", param_hint="--workers")
    names = experiments.select(only)
    if not names:
        raise typer.BadParameter(f"no experiment matches {only!r}", param_hint="--only")
    try:
        seed_list = parse_seeds(seeds) if seeds is not None else [seed]
    except ValueError as exc:
        raise typer.BadParameter(str(exc), param_hint="--seeds") from None
    store = RunStore(out)
    results = {}
    if resume:
        for n in names:
            for s in seed_list:
                r = store.load(n, s, quick)
                if r is not None:
                    results[(n, s)] = r
        if results:
            console.print(f"resuming: {len(results)} finished run(s) reused from {store.folder}")
    tasks = [(n, s) for n in names for s in seed_list if (n, s) not in results]
    if workers is None:
        workers = max(1, min(len(tasks) or 1, os.cpu_count() or 1))
    if tasks:
        results.update(_run_many(tasks, quick, workers, scheduler, str(out / "logs"), store))
    items = [results[(n, seed_list[0])] for n in names]
    across = None
    if len(seed_list) > 1:
        across = {n: [results[(n, s)] for s in seed_list] for n in names}
    title = "continuumkit reproduction" + (" (quick)" if quick else "")
    paths = write_report(items, out, title=title, across_seeds=across)
    for it in items:
        if not isinstance(it, Failure):
            out_console.print(_result_table(it))
    failed = sorted({n for (n, _), r in results.items() if isinstance(r, Failure)})
    console.print(f"report written to {paths['md']} and {paths['html']}")
    if failed:
        console.print(f"[red]failed:[/red] {', '.join(failed)} (tracebacks in {out / 'logs'})")
        raise typer.Exit(1)


@app.command("bench")
def bench(
    quick: Annotated[bool, typer.Option("--quick", help="smaller problems, fewer repeats")] = False,
    only: Annotated[str | None, typer.Option(help="shell pattern of benchmark names")] = None,
    cores: Annotated[int, typer.Option(min=0, help="pin to this many cores (0: no pinning)")] = 1,
    json_path: Annotated[
        Path | None,
        typer.Option(
            "--json", help="also save the run (machine, date, figures) as JSON for the docs page"
        ),
    ] = None,
) -> None:
    """Run the speed benchmarks and print them next to their targets."""
    from continuumkit import bench as bench_mod

    if cores and hasattr(os, "sched_setaffinity"):
        available = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, set(available[:cores]))
    results = bench_mod.run_all(only, quick=quick)
    if not results:
        raise typer.BadParameter(f"no benchmark matches {only!r}", param_hint="--only")
    table = Table(title=f"benchmarks (pinned to {cores or 'all'} core(s), medians)")
    for col in ("benchmark", "value", "unit", "target", "meets", "compile [s]", "baseline", "x"):
        table.add_column(col)
    for r in results:
        table.add_row(
            r.name,
            format_value(r.value),
            r.unit,
            format_value(r.target),
            format_value(r.meets_target),
            format_value(r.compile_s),
            f"{r.baseline}: {format_value(r.baseline_value)}" if r.baseline else "",
            format_value(r.speedup),
        )
    out_console.print(table)
    if json_path is not None:
        from continuumkit.bench.page import run_record

        record = run_record([r.to_dict() for r in results], quick, only, cores)
        json_path.write_text(json.dumps(record, indent=2))


@app.command("record")
def record_cmd(
    experiment: Annotated[
        str,
        typer.Argument(
            help="growing-reach-free (magnet), cable-step (observer), ogpoe-ctr-free "
            "(ogpoe-ctr) or segmentation-ctr (segmentation)"
        ),
    ],
    out: Annotated[Path, typer.Option(help="the recording to write (must not exist)")],
    fmt: Annotated[
        str, typer.Option("--format", help="mcap (ROS 2, default), sqlite3, ros1 or csv")
    ] = "mcap",
    seed: Annotated[int, typer.Option(min=0, help="random seed")] = 0,
    full: Annotated[bool, typer.Option("--full", help="the experiment's full length")] = False,
) -> None:
    """Write a simulated run as a real recording (measurements plus ground-truth topics)."""
    from continuumkit.playback import RECORDABLE, record

    if experiment not in RECORDABLE:
        raise typer.BadParameter(
            f"recordable experiments: {', '.join(sorted(RECORDABLE))}", param_hint="EXPERIMENT"
        )
    try:
        rec = record(experiment, out, seed=seed, quick=not full, format=fmt)
    except (FileExistsError, ValueError) as exc:
        console.print(f"[red]record failed:[/red] {exc}")
        raise typer.Exit(1) from None
    console.print(f"recording written to {rec.path}; replay configuration {rec.config_path}")
    table = Table(title=f"live {rec.method} errors (a replay must give the same)")
    table.add_column("metric")
    table.add_column("value")
    for k, v in rec.live_metrics.items():
        table.add_row(k, format_value(v))
    out_console.print(table)


@app.command("replay")
def replay_cmd(
    recording: Annotated[Path, typer.Argument(help="a .bag, a ROS 2 bag folder or a .csv")],
    method: Annotated[
        str | None,
        typer.Option(
            help="magnet, observer, ogpoe-ctr or segmentation (default: the configuration's)"
        ),
    ] = None,
    config: Annotated[
        Path | None, typer.Option(help="TOML configuration (default: RECORDING.toml)")
    ] = None,
    out: Annotated[Path | None, typer.Option(help="also write a report to this folder")] = None,
) -> None:
    """Run an estimator over a recording and report its errors against the truth topic."""
    from continuumkit.io import RecordingError
    from continuumkit.playback import replay

    try:
        result = replay(recording, config=config, method=method)
    except (FileNotFoundError, RecordingError, ValueError) as exc:
        console.print(f"[red]replay failed:[/red] {exc}")
        raise typer.Exit(1) from None
    out_console.print(_result_table(result))
    if out is not None:
        paths = write_report([result], out, title=f"continuumkit: {result.name}")
        console.print(f"report written to {paths['md']} and {paths['html']}")


@app.command("warmup")
def warmup(
    only: Annotated[
        str | None, typer.Option(help="shell pattern of task names ('lib:*', 'exp:ogpoe-*')")
    ] = None,
    list_tasks: Annotated[bool, typer.Option("--list", help="list the tasks and exit")] = False,
) -> None:
    """Compile the library's and the experiments' programs into the persistent cache."""
    from continuumkit import warmup as warmup_mod

    names = warmup_mod.select(only)
    if not names:
        raise typer.BadParameter(f"no warm-up task matches {only!r}", param_hint="--only")
    if list_tasks:
        for n in names:
            out_console.print(n)
        return
    from continuumkit.runtime import CompileCounter, cache_dir

    folder = cache_dir()
    console.print(
        f"compilation cache: {folder}" if folder else "compilation cache is off: nothing persists"
    )
    failed = []
    with _progress_bar() as bar, CompileCounter() as counter:
        task = bar.add_task("warmup", total=len(names), message="")
        for n in names:
            bar.update(task, message=n)
            try:
                warmup_mod.run(n)
            except Exception as exc:  # report and go on: one broken task must not stop the rest
                failed.append(f"{n}: {type(exc).__name__}: {exc}")
            bar.update(task, advance=1)
    console.print(
        f"{counter.programs} programs: {counter.backend_compiles} compiled, "
        f"{counter.cache_hits} loaded from the cache"
    )
    if failed:
        console.print("[red]failed:[/red] " + "; ".join(failed))
        raise typer.Exit(1)


data_app = typer.Typer(no_args_is_help=True, help="Fetch or register data sets.")
app.add_typer(data_app, name="data")


@data_app.command("sarcos")
def data_sarcos(
    path: Annotated[
        Path | None,
        typer.Option(help="folder that already holds sarcos_inv.mat and sarcos_inv_test.mat"),
    ] = None,
) -> None:
    """Download SARCOS (sha256 recorded and verified), or register a local copy with --path."""
    from continuumkit import datasets

    try:
        folder = datasets.register_sarcos(path) if path else datasets.fetch_sarcos()
    except datasets.DatasetNotFoundError as exc:
        raise typer.BadParameter(str(exc), param_hint="--path") from None
    data = datasets.sarcos(folder)
    console.print(
        f"SARCOS ready in {folder}: {data.X_train.shape[0]} train / {data.X_test.shape[0]} "
        "test samples"
    )


# click's UsageError (bad option, missing argument, BadParameter); typer re-exports only the
# subclass, and newer typer versions vendor click, so find it from the subclass.
_USAGE_ERROR = next(c for c in typer.BadParameter.__mro__ if c.__name__ == "UsageError")


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status (2 for bad arguments)."""
    command = typer.main.get_command(app)
    try:
        rv = command.main(args=argv, prog_name="continuumkit", standalone_mode=False)
    except _USAGE_ERROR as exc:
        ctx = getattr(exc, "ctx", None)
        hint = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
        print(f"continuumkit: error: {exc.format_message()}{hint}", file=sys.stderr)
        return 2
    except typer.Exit as exc:
        return exc.exit_code
    except typer.Abort:
        print("continuumkit: aborted", file=sys.stderr)
        return 130
    return rv if isinstance(rv, int) else 0


if __name__ == "__main__":
    sys.exit(main())
