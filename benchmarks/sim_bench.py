"""Simulator speed: real-time factor with the ideal camera and with rendering (render only,
no detection), physics steps per second. Wall and CPU time are both printed (the machine
is shared; CPU time is the fairer figure under contention).

    python benchmarks/sim_bench.py [--duration S] [--repeats N] [--json]
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from pathlib import Path

import click

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sim.backend import SimConfig, make_sim  # noqa: E402
from stabilizer.arm.kinematics import START_EXT_MOTOR_RAD, START_PAN_RAD
from stabilizer.interfaces import JointGoal


def one_run(camera: str, duration_s: float, blur: bool, seed: int) -> dict:
    """Closed-loop-shaped run: consume every frame and send a goal per frame."""
    sim = make_sim(SimConfig(camera=camera, duration_s=duration_s, blur=blur, seed=seed))
    goal = JointGoal(START_PAN_RAD, START_EXT_MOTOR_RAD)
    w0, c0 = time.perf_counter(), time.process_time()
    for _ in sim.camera.frames():
        sim.arm.send(goal)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    steps = sim.truth.n - 1
    return {"sim_s": sim.t_s, "wall_s": wall, "cpu_s": cpu, "steps": steps}


def physics_only(duration_s: float) -> dict:
    """Physics + bus only (no camera): advance the world in 20 ms chunks."""
    sim = make_sim(SimConfig(camera="ideal", duration_s=duration_s))
    w0, c0 = time.perf_counter(), time.process_time()
    t = 0.0
    while t < duration_s:
        t += 0.02
        sim.advance_to(t)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    return {"sim_s": sim.t_s, "wall_s": wall, "cpu_s": cpu, "steps": sim.truth.n - 1}


@click.command()
@click.option("--duration", type=float, default=20.0, show_default=True)
@click.option("--repeats", type=int, default=3, show_default=True)
@click.option("--json", "as_json", is_flag=True)
def main(duration, repeats, as_json):
    cases = {"physics+bus only": lambda s: physics_only(duration),
             "ideal camera": lambda s: one_run("ideal", duration, True, s),
             "rendering, blur": lambda s: one_run("render", duration, True, s),
             "rendering, no blur": lambda s: one_run("render", duration, False, s)}
    out = {}
    for name, fn in cases.items():
        runs = [fn(seed) for seed in range(repeats)]
        out[name] = {
            "rtf_wall_median": statistics.median(r["sim_s"] / r["wall_s"] for r in runs),
            "rtf_cpu_median": statistics.median(r["sim_s"] / r["cpu_s"] for r in runs),
            "physics_steps_per_s_cpu": statistics.median(r["steps"] / r["cpu_s"] for r in runs),
        }
    if as_json:
        click.echo(json.dumps(out))
        return
    cfg = SimConfig()
    click.echo(f"sim benchmark: {duration:g} s simulated x {repeats} runs, medians "
               f"({1e-3 / cfg.physics_dt_s:g} kHz physics, {cfg.bus_rate_hz:g} Hz bus, "
               f"{cfg.camera_rate_hz:g} Hz camera)")
    click.echo(f"{'case':22s} {'RTF wall':>9s} {'RTF cpu':>9s} {'steps/s cpu':>12s}")
    for name, r in out.items():
        click.echo(f"{name:22s} {r['rtf_wall_median']:9.1f} {r['rtf_cpu_median']:9.1f} "
                   f"{r['physics_steps_per_s_cpu']:12.0f}")
    ideal, render = out["ideal camera"], out["rendering, blur"]
    click.echo(f"targets: ideal >= 30x ({ideal['rtf_cpu_median']:.1f}x cpu), rendering >= 5x "
               f"({render['rtf_cpu_median']:.1f}x cpu); rendering costs "
               f"{ideal['rtf_cpu_median'] / render['rtf_cpu_median']:.1f}x the ideal camera")


if __name__ == "__main__":
    main()
