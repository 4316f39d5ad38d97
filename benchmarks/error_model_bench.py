"""Closed-loop figure of `stabilize --error-model` (windowed Transformer error compensation,
docs/reference.md §9):
train loop-error models on simulated sessions of some seeds, test on held-out seeds, mean
|dx| and |dy| with and without the feedforward for the same controller configuration.

For each configuration (the paper's `ar --horizon 2`, and `ar --horizon 2 --preview`):
1. record `stabilize --record` sessions of the TRAIN seeds (that configuration, no model);
2. the configuration alone on the TEST seeds (the reference);
3. `errmodel train --error loop` on the TRAIN sessions for each horizon in HORIZONS: 2 (the
   predictor's k; too short) and `servo` (stabilizer.errmodel.model.servo_horizons: the
   correction returned at a tick is aimed from the next one and the servo follows after its
   delay plus group delay, 4 frames for dx / pan, 9 for dy / extension at 26 Hz), with the
   validated shrink and, for servo, the shrink forced to 1; each run on the TEST seeds;
4. a second iteration: TRAIN sessions recorded WITH the servo-horizon model in the loop, a
   second stage trained on them, both in the loop on the TEST seeds.

Sessions are recorded with the rendered camera (a recording needs images); the TEST runs use
the ideal camera (4x faster; with and without the model alike).

    .venv/bin/python benchmarks/error_model_bench.py [--sessions DIR] [--kind linear]

Sessions and models are kept in DIR (default: a temporary folder) between runs.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import click
import numpy as np

TRAIN = (1, 2, 3)
TEST = (11, 12, 13)
DURATION_S = 60.0
HORIZONS = ("2", "servo")
TEST_CAMERA = ("--camera", "ideal")
CONFIGS = {"ar k=2": ("--predict", "ar", "--horizon", "2"),
           "ar k=2 preview": ("--predict", "ar", "--horizon", "2", "--preview")}


def _run(module: str, *args) -> str:
    r = subprocess.run([sys.executable, "-m", module, *map(str, args)], capture_output=True,
                       text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    if r.returncode != 0:
        raise SystemExit(f"{module} {' '.join(map(str, args))}: exit {r.returncode}: "
                         f"{r.stderr.strip()}")
    return r.stdout


def stabilize(config, seed: int, models=(), record: Path | None = None) -> dict:
    """One `stabilize --json` run of a configuration on one seed."""
    args = [*config, "--duration", DURATION_S, "--seed", seed, "--json",
            *(TEST_CAMERA if record is None else ())]
    for m in models:
        args += ["--error-model", m]
    if record is not None:
        args += ["--record", record]
    return json.loads(_run("stabilizer.app.stabilize_cli", *args))


def recorded(folder: Path, tag: str, config, models=()) -> list[Path]:
    """TRAIN sessions of a configuration (recorded once, then reused)."""
    out = []
    for s in TRAIN:
        path = folder / f"{tag}_seed{s}"
        if not path.is_dir():
            stabilize(config, s, models, path)
        out.append(path)
    return out


def train(sessions, horizon: int, kind: str, save: Path) -> dict:
    """`errmodel train --error loop` (made once, then reused); its JSON report."""
    report = save.with_suffix(".report.json")
    if not save.is_file():
        js = _run("stabilizer.app.errmodel_cli", "train", *sessions, "--error", "loop", "--model",
                  kind, "--horizon", horizon, "--save", save, "--json")
        report.write_text(js)
    js = json.loads(report.read_text())
    return {**js["models"][kind], "horizons": js["horizons"]}


def unshrunk(model: Path) -> Path:
    """The same model with the shrink set to 1 (the raw prediction fed forward)."""
    d = json.loads(model.read_text())
    d["meta"]["shrink"] = [1.0, 1.0]
    out = model.with_name(model.stem + "_noshrink.json")
    out.write_text(json.dumps(d))
    return out


def score(config, models=()) -> tuple[float, float]:
    """Mean |dx|, |dy| (cm) over the TEST seeds."""
    runs = [stabilize(config, s, models) for s in TEST]
    return (float(np.mean([r["mean_abs_dx_cm"] for r in runs])),
            float(np.mean([r["mean_abs_dy_cm"] for r in runs])))


def line(name: str, xy, ref=None) -> str:
    s = f"    {name:34s} |dx| {xy[0]:6.3f} cm  |dy| {xy[1]:6.3f} cm"
    if ref is not None:
        s += f"   {100 * (xy[0] / ref[0] - 1):+6.1f} % / {100 * (xy[1] / ref[1] - 1):+6.1f} %"
    return s


@click.command()
@click.option("--sessions", type=click.Path(path_type=Path), default=None,
              help="Folder for the recorded sessions and models (kept between runs).")
@click.option("--kind", type=click.Choice(["linear", "mlp", "transformer"]), default="linear",
              show_default=True, help="Window model of the error models.")
def main(sessions, kind):
    folder = sessions or Path(tempfile.gettempdir()) / "error_model_bench"
    folder.mkdir(parents=True, exist_ok=True)
    w0 = time.perf_counter()
    print(f"stabilize --error-model, sim closed loop: train seeds {list(TRAIN)}, test seeds "
          f"{list(TEST)}, {DURATION_S:g} s each (recorded: rendered camera, tested: ideal); "
          f"{kind} loop-error models; "
          "mean over the test seeds (change against the configuration alone)")
    for name, config in CONFIGS.items():
        tag = name.replace(" ", "_").replace("=", "")
        print(f"== {name}")
        ref = score(config)
        print(line("alone", ref))
        base = recorded(folder, tag, config)
        first = None
        for h in HORIZONS:
            m = folder / f"{tag}_{kind}_h{h}.json"
            rep = train(base, h, kind, m)
            mean = rep["table"]["mean"]["improvement_pct"]
            print(f"    h={h} (frames {rep['horizons']}): offline test-part MAE {mean:+.1f} %, "
                  "shrink "
                  f"{rep['shrink'][0]:.2f} / {rep['shrink'][1]:.2f}")
            print(line(f"+error-model h={h}", score(config, [m]), ref))
            if h == "servo":
                print(line(f"+error-model h={h}, shrink 1", score(config, [unshrunk(m)]), ref))
                first = m
        second = recorded(folder, f"{tag}_ff1", config, [first])
        m2 = folder / f"{tag}_{kind}_stage2.json"
        rep = train(second, "servo", kind, m2)
        print(f"    stage 2 (sessions with stage 1 in the loop): offline "
              f"{rep['table']['mean']['improvement_pct']:+.1f} %, shrink "
              f"{rep['shrink'][0]:.2f} / {rep['shrink'][1]:.2f}")
        print(line("+error-model stage 1 + stage 2", score(config, [first, m2]), ref))
    ch = resource.getrusage(resource.RUSAGE_CHILDREN)
    print(f"total wall {time.perf_counter() - w0:.0f} s, CPU of the runs "
          f"{ch.ru_utime + ch.ru_stime:.0f} s")


if __name__ == "__main__":
    main()
