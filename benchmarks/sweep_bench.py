"""Acceptance of `stabilize-sweep`, the grid of runs on Dask: a 24-cell grid (2 predictors
x 2 horizons x 2 controllers x 3 seeds, 30 s, ideal camera) on a LocalCluster of 1 and of 2
workers in one run (wall time and speed-up; workers started and warmed before the clock
starts, and the cluster start-up reported apart), and every cell against the standalone
console script `stabilize ARGV --json` (each in its own process; all keys but
realtime_factor).

    python benchmarks/sweep_bench.py [--duration 30] [--seeds 3] [--no-check]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from stabilizer.sweep import cli as sweep  # noqa: E402
from stabilizer.sweep import grid  # noqa: E402

TIMING_KEYS = {"realtime_factor"}


def warm(_=None) -> int:
    """Import the command and its experiment (what a worker's first cell imports) on a
    worker before the clock starts."""
    import stabilizer.app.compare  # noqa: F401
    import stabilizer.app.stabilize_cli  # noqa: F401
    import stabilizer.app.training  # noqa: F401
    return os.getpid()


def timed_sweep(cells, workers: int):
    """(start-up s, grid wall s, results by key) on a fresh LocalCluster of `workers`."""
    t0 = time.perf_counter()
    with sweep.dask_client(workers, None) as client:
        client.run(warm)
        startup = time.perf_counter() - t0
        run = sweep.run_cells(cells, client)
    assert not run.failed, run.failed[0]
    busy_s = sum(o.wall_s for o in run.outcomes.values())
    return startup, run.wall_s, busy_s, {k: o.result for k, o in run.outcomes.items()}


def standalone(cell) -> dict:
    exe = Path(sys.executable).parent / "stabilize"
    proc = subprocess.run([exe, *cell.argv, "--json"], capture_output=True, text=True,
                          cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def strip(d: dict) -> dict:
    return {k: v for k, v in d.items() if k not in TIMING_KEYS}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", default="30")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--no-check", action="store_true",
                    help="time only: skip the standalone runs")
    args = ap.parse_args(argv)
    axes = grid.Axes()
    axes.values.update(predictors=["ar", "kalman-cv"], horizons=["2", "4,6"],
                       controllers=["ik", "preview"], cameras=["ideal"],
                       seeds=[str(s) for s in range(args.seeds)], durations=[args.duration])
    cells = grid.expand(axes)
    print(f"grid: {len(cells)} cells (predict ar, kalman-cv x horizon 2 and 4,6 x controller "
          f"ik,preview x {args.seeds} seeds), {args.duration} s, ideal camera; "
          f"load before: {os.getloadavg()[0]:.2f}")
    results = {}
    walls = {}
    for workers in (1, 2):
        startup, wall, busy_s, results[workers] = timed_sweep(cells, workers)
        walls[workers] = wall
        print(f"  {workers} worker(s): grid {wall:.1f} s (cluster start-up and warm-up "
              f"{startup:.1f} s apart); cells running at once on average "
              f"{busy_s / wall:.2f} (sum of cell wall times / grid wall); load "
              f"{os.getloadavg()[0]:.2f}")
    print(f"  speed-up 2 vs 1 worker: {walls[1] / walls[2]:.2f}x (target >= 1.6x)")
    if args.no_check:
        return
    same_12 = all(strip(results[1][c.key]) == strip(results[2][c.key]) for c in cells)
    t0 = time.perf_counter()
    with ThreadPoolExecutor(2) as pool:
        alone = dict(zip((c.key for c in cells), pool.map(standalone, cells)))
    equal = sum(strip(results[2][c.key]) == strip(alone[c.key]) for c in cells)
    print(f"  standalone `stabilize ARGV --json` ({time.perf_counter() - t0:.0f} s, 2 at a "
          f"time): {equal} of {len(cells)} cells equal in every key but realtime_factor; "
          f"1-worker and 2-worker sweeps equal: {same_12}")
    if equal != len(cells) or not same_12:
        sys.exit(3)


if __name__ == "__main__":
    main()
