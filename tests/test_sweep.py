"""`stabilize-sweep`, the grid of runs: every cell equals the standalone `stabilize --json` run, a
worker killed mid-sweep loses no cell and duplicates none, --resume after an interruption
runs only the missing cells, a cluster of separate `dask scheduler` / `dask worker`
processes on 127.0.0.1 runs a grid through --scheduler, and the CLI contract."""

from __future__ import annotations

import csv
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from stabilizer.app import stabilize_cli as cli
from stabilizer.sweep import cli as sweep
from stabilizer.sweep import grid
from stabilizer.sweep.table import ResultsTable, summarise

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
TIMING_KEYS = {"realtime_factor"}
"""Keys of `stabilize --json` that measure the machine, not the run."""


def standalone(argv, capsys) -> dict:
    """`stabilize ARGV --json` run alone (the console entry point in this process)."""
    capsys.readouterr()
    assert cli.main([*argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def table_rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def assert_same_run(row: dict, alone: dict) -> None:
    """A table row (decoded) holds every non-timing key of the standalone JSON, equal."""
    for k, v in alone.items():
        if k not in TIMING_KEYS:
            assert row[k] == v, (k, row[k], v)


def grid_args(*axes: str) -> list[str]:
    return ["--cameras", "ideal", "--durations", "2", *axes]


@pytest.fixture(scope="module")
def local_client():
    """One LocalCluster of two worker processes (nannies) for the API tests of this module."""
    with sweep.dask_client(2, None) as client:
        yield client


def _axes(**values) -> grid.Axes:
    axes = grid.Axes()
    for axis, v in {"cameras": ["ideal"], "durations": ["2"], **values}.items():
        axes.values[axis] = grid.axis_values(axis, v)
    return axes


def test_cells_equal_standalone_runs(tmp_path, capsys, local_client):
    cells = grid.expand(_axes(predictors=["ar"], horizons=["2", "3,4"],
                              controllers=["preview", "mpc"], seeds=["3"]))
    table = ResultsTable(tmp_path / "r.csv", resume=False)
    run = sweep.run_cells(cells, local_client, table=table)
    assert not run.failed and len(run.outcomes) == 4
    read_back = ResultsTable(tmp_path / "r.csv", resume=True)
    assert len(table_rows(tmp_path / "r.csv")) == 4
    for cell in cells:
        alone = standalone(list(cell.argv), capsys)
        assert_same_run(read_back.rows[cell.key], alone)
        assert {k: v for k, v in run.outcomes[cell.key].result.items()
                if k not in TIMING_KEYS} == {k: v for k, v in alone.items()
                                             if k not in TIMING_KEYS}
    # the summary ranks by the table's own numbers: the best has the least |dx| + |dy|
    best = summarise(read_back.rows.values())["ar11"][0]
    assert best.score == min(r["mean_abs_dx_cm"] + r["mean_abs_dy_cm"]
                             for r in read_back.rows.values())


def test_worker_killed_mid_sweep_loses_and_duplicates_no_cell(tmp_path, capsys, local_client):
    client = local_client
    cells = grid.expand(_axes(predictors=["ar"], controllers=["ik", "preview"], seeds=["0-2"]))
    table = ResultsTable(tmp_path / "r.csv", resume=False)
    pids = client.run(os.getpid)
    killed = []

    def kill_a_busy_worker(cell, outcome):
        busy = [w for w, keys in client.processing().items() if keys and w in pids]
        if busy and not killed:
            os.kill(pids[busy[0]], signal.SIGKILL)
            killed.append(busy[0])

    run = sweep.run_cells(cells, client, retries=1, table=table, on_finished=kill_a_busy_worker)
    assert killed and not run.failed
    rows = table_rows(tmp_path / "r.csv")
    assert sorted(r["cell_key"] for r in rows) == sorted(c.key for c in cells)
    last = cells[-1]
    assert_same_run(ResultsTable(tmp_path / "r.csv", resume=True).rows[last.key],
                    standalone(list(last.argv), capsys))


def test_resume_after_interruption_runs_only_the_missing_cells(tmp_path, capsys):
    out = tmp_path / "r.csv"
    args = [*grid_args("--predictors", "ar,none", "--seeds", "0-1"), "-o", str(out)]
    proc = subprocess.Popen([BIN / "stabilize-sweep", *args, "--workers", "1"], cwd=ROOT,
                            text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and proc.poll() is None:
        if out.exists() and out.read_text().count("\n") >= 2:  # header + 1 cell
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "stabilize-sweep: interrupted"
    finished = out.read_bytes()
    n_done = len(table_rows(out))
    assert 1 <= n_done < 4
    with open(out, "a") as fh:  # a row cut by a crash is dropped, and its cell runs again
        fh.write("deadbeefdeadbeef,--predict")
    proc = subprocess.run([BIN / "stabilize-sweep", *args, "--resume", "--json", "--workers",
                           "1", "--plot", tmp_path / "s.png"],
                          capture_output=True, text=True, cwd=ROOT, timeout=240)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert (report["ran"], report["already_done"], report["failed"]) == (4 - n_done, n_done, 0)
    assert out.read_bytes().startswith(finished)
    keys = [r["cell_key"] for r in table_rows(out)]
    assert len(keys) == 4 == len(set(keys))
    assert (tmp_path / "s.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [c["seeds"] for c in report["summary"]["ar11"]] == [2, 2]
    # a finished table resumed: nothing runs (no cluster starts), nothing changes
    before = out.read_bytes()
    capsys.readouterr()
    assert sweep.main([*args, "--resume", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["ran"] == 0 and out.read_bytes() == before


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_cluster_of_separate_processes_through_scheduler(tmp_path, capsys):
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    common = ["--no-dashboard"]
    procs = [subprocess.Popen([BIN / "dask", "scheduler", "--host", "127.0.0.1", "--port",
                               str(port), *common], stderr=subprocess.DEVNULL, cwd=tmp_path)]
    try:
        procs += [subprocess.Popen([BIN / "dask", "worker", address, "--nthreads", "1",
                                    "--host", "127.0.0.1", "--no-nanny", *common],
                                   stderr=subprocess.DEVNULL, cwd=tmp_path) for _ in range(2)]
        out = tmp_path / "r.csv"
        proc = subprocess.run([BIN / "stabilize-sweep",
                               *grid_args("--predictors", "ar", "--seeds", "0-1"),
                               "-o", out, "--scheduler", address, "--json"],
                              capture_output=True, text=True, cwd=ROOT, timeout=240)
        assert proc.returncode == 0, proc.stderr
    finally:
        for p in procs[::-1]:  # the workers first: a worker left alone retries its scheduler
            p.terminate()
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=10)
    table = ResultsTable(out, resume=True)
    assert sorted(r["seed"] for r in table.rows.values()) == [0, 1]
    for row in table.rows.values():
        assert row["worker"].startswith("tcp://127.0.0.1:")
        assert_same_run(row, standalone(row["argv"].split(), capsys))


def one_line_error(capsys, argv) -> str:
    code = sweep.main(argv)
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1, (code, err)
    return err


@pytest.mark.parametrize("argv, message", [
    (["--controllers", "lqr"], "controllers: must be one of ik, preview, mpc"),
    (["--predictors", "bogus"], "--predict"),
    (["--horizons", "99"], "--horizon"),
    (["--seeds", "3-1"], "empty range"),
    (["--durations", "-1"], "--duration"),
    (["--", "--json"], "fixed argument --json"),
    (["--", "--seed", "4"], "the seeds axis"),
    (["--controllers", "mpc", "--", "--preview"], "the controllers axis"),
    (["--resume", "--force"], "choose one"),
])
def test_bad_grid_is_one_line_and_exit_2(tmp_path, capsys, argv, message):
    err = one_line_error(capsys, ["-o", str(tmp_path / "r.csv"), *argv])
    assert message in err
    assert not (tmp_path / "r.csv").exists()


def test_bad_toml_grid(tmp_path, capsys):
    bad = tmp_path / "g.toml"
    bad.write_text('predictors = ["ar"]\nhorizon = [2]\n')
    assert "unknown key(s) horizon" in one_line_error(
        capsys, ["--grid", str(bad), "-o", str(tmp_path / "r.csv")])
    bad.write_text("predict = [")
    assert "not TOML" in one_line_error(capsys, ["--grid", str(bad), "-o", str(tmp_path / "r")])


def test_toml_grid_and_flags(tmp_path, capsys):
    g = tmp_path / "g.toml"
    g.write_text('predictors = ["ar", "none"]\nhorizons = [2, "4,6"]\nseeds = "0-2"\n'
                 'cameras = "ideal"\ndurations = 3\nargs = ["--drop", "0.1"]\n')
    assert sweep.main(["--grid", str(g), "--seeds", "5", "-o", str(tmp_path / "r.csv"),
                       "--dry-run"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 4  # the flag's seed replaces the file's three
    assert lines[1] == ("todo stabilize --predict ar --horizon 4,6 --camera ideal --seed 5 "
                        "--motion ar11 --duration 3 --drop 0.1")


def test_existing_output_needs_force(tmp_path, capsys):
    out = tmp_path / "r.csv"
    out.write_text("precious\n")
    assert "exists; use --force" in one_line_error(capsys, ["-o", str(out)])
    assert out.read_text() == "precious\n"
    assert "not a sweep table" in one_line_error(capsys, ["-o", str(out), "--resume"])


def test_shared_options_keep_their_one_help_text():
    """The CLI contract's rule (tests/test_cli_contract.py): --json and --force are clikit's;
    the axes are plural (--seeds, --durations), never a second --seed or --duration."""
    import clikit
    from clikit import options as shared

    opts = {o: p for p in sweep.command.params for o in p.opts}
    assert opts["--json"].help == shared.JSON_HELP and opts["--force"].help == shared.FORCE_HELP
    assert "--seed" not in opts and "--duration" not in opts and "-h" in \
        sweep.command.context_settings["help_option_names"]
    assert sweep.command.epilog == clikit.epilog("stabilize-sweep")
