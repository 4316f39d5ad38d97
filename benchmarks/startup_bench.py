"""Start-up benchmark: how long each console script takes to answer `--help`, beyond the
interpreter's own start.

Run from the project root:  python benchmarks/startup_bench.py [--runs 5] [--json]
For each console script of pyproject.toml [project.scripts]: the median wall time of RUNS
runs of `SCRIPT --help` minus the median of RUNS runs of `python -c pass`, beside the
0.5 s target. The scripts are the ones installed beside this interpreter (the venv's bin);
tests/test_startup.py checks the import graph behind the same commands.
"""

from __future__ import annotations

import json
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

import click

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 0.5
"""`--help` may take at most this long beyond the interpreter's start (s)."""


def console_scripts() -> list[str]:
    """The console scripts' names, in pyproject.toml order."""
    return list(tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"])


def script_path(name: str) -> str:
    """The installed script beside this interpreter, else the one on PATH."""
    beside = Path(sys.executable).parent / name
    found = str(beside) if beside.exists() else shutil.which(name)
    if found is None:
        raise click.ClickException(f"console script {name!r} is not installed "
                                   "(pip install -e . in this environment)")
    return found


def median_wall_s(argv: list[str], runs: int) -> float:
    """Median wall time (s) of `runs` runs of argv (output discarded, exit 0 required)."""
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True,
                       cwd=ROOT)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--runs", type=click.IntRange(1), default=5, show_default=True,
              help="Runs per command; the median is reported.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object instead.")
def main(runs: int, as_json: bool) -> None:
    """Median `SCRIPT --help` time beyond `python -c pass`, per console script."""
    base_s = median_wall_s([sys.executable, "-c", "pass"], runs)
    rows = {name: median_wall_s([script_path(name), "--help"], runs) - base_s
            for name in console_scripts()}
    if as_json:
        click.echo(json.dumps({"runs": runs, "python_c_pass_s": base_s, "target_s": TARGET_S,
                               "help_beyond_python_s": rows}))
        return
    click.echo(f"`python -c pass`: median {base_s:.3f} s of {runs} runs")
    click.echo(f"{'command':<22s} {'--help - python (s)':>20s} {'target (s)':>11s}  verdict")
    for name, s in rows.items():
        verdict = "ok" if s < TARGET_S else "SLOW"
        click.echo(f"{name:<22s} {s:>20.3f} {TARGET_S:>11.1f}  {verdict}")
    slow = sum(s >= TARGET_S for s in rows.values())
    click.echo(f"{len(rows) - slow} of {len(rows)} commands under the target")


if __name__ == "__main__":
    main()
