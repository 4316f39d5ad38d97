"""Why the wearable arm's AR(11) closed loop hardly depends on its kinematics:
per seeded as-built arm, the loop with the build's own parameters (perfect kinematics), with
the drawing's, with one parameter group put back to the drawing's at a time, and with the
IK's pinion radius scaled by 1 -/+ GAIN_STEP (the extension's effective gain 1 +/- GAIN_STEP).
No sweeps: the --arm-calibration files hold the seeded truth (sim.as_built), so every
difference is the kinematics' alone; errors on the true end-effector, same seeds and motion.

What it shows (docs/design.md's eq.-1 IK; the target is the model's own start pose):
  - the base-tag offset cancels between the target and the IK (the loop is unchanged to
    the printed digits), the extension zero too but for the encoder's tick rounding of the
    goals: the horn offset and the pinion radius are what act;
  - the horn offset rotates the compensation of a base displacement, the pinion radius scales
    the extension's; either adds a few tenths of a mm, first order in the displacement, to a
    ~3 cm lag error, so mean |d| moves by its correlation with the lag error's sign;
  - for the mean-reverting AR(11) wearer and a loop that lags it, a lower extension gain
    lowers mean |dy| (shrinkage towards the mean): a drawing radius above the build's
    under-drives the extension and helps, below it hurts. Which one a build is, is the
    luck of its pinion tolerance, not a property of the calibration.

Run from the project root:  python benchmarks/arm_loop_attribution.py [--seeds 5]
Eight 20 s closed loops per seed (rendered camera): 5 min wall for 5 seeds on a loaded machine.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import click
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from arm_calibration_bench import LOOPS, loop, print_cost, true_params  # noqa: E402

from stabilizer.arm.calibration import FORMAT  # noqa: E402
from stabilizer.arm.model import NOMINAL_PARAMS, PARAM_NAMES  # noqa: E402

GAIN_STEP = 0.005
"""Half a per cent of extension gain: inside the builds' +/-1 % pinion tolerance."""
GROUPS = {"base tag": ("base_tag_x_m", "base_tag_y_m"), "horn": ("pan_offset_rad",),
          "ext zero": ("ext_zero_m",), "pinion": ("pinion_radius_m",)}
"""Parameter groups put back to the drawing's one at a time."""


def arm_file(path: Path, params: np.ndarray) -> Path:
    """A calibration file `stabilize --arm-calibration` reads, holding these parameters."""
    path.write_text(json.dumps({"format": FORMAT, "params": params.tolist(),
                                "parameters": [{"name": n} for n in PARAM_NAMES]}))
    return path


def variants(build_seed: int) -> dict[str, np.ndarray | None]:
    """The kinematics to run: None is the drawing's (no file)."""
    truth = true_params(build_seed)
    out: dict[str, np.ndarray | None] = {"true build": truth, "drawing": None}
    for name, members in GROUPS.items():
        p = truth.copy()
        for m in members:
            p[PARAM_NAMES.index(m)] = NOMINAL_PARAMS[PARAM_NAMES.index(m)]
        out[f"drawing {name}"] = p
    for sign in (-1, 1):
        p = truth.copy()
        p[PARAM_NAMES.index("pinion_radius_m")] /= 1 + sign * GAIN_STEP
        out[f"gain {1 + sign * GAIN_STEP:g}"] = p
    return out


@click.command()
@click.option("--seeds", default=5, show_default=True)
def main(seeds: int) -> None:
    t0, c0 = time.perf_counter(), time.process_time()
    slopes = []
    with tempfile.TemporaryDirectory() as tmp:
        for s in range(seeds):
            base = ["--as-built", str(s), "--seed", str(s), *LOOPS["ar11"]]
            res = {}
            for name, params in variants(s).items():
                extra = [] if params is None else [
                    "--arm-calibration", str(arm_file(Path(tmp) / "arm.json", params))]
                r = loop([*base, *extra])
                res[name] = (r["mean_abs_dx_cm"] * 10, r["mean_abs_dy_cm"] * 10)
            ratio = true_params(s)[PARAM_NAMES.index("pinion_radius_m")] / NOMINAL_PARAMS[
                PARAM_NAMES.index("pinion_radius_m")]
            lo, hi = (res[f"gain {1 + k * GAIN_STEP:g}"][1] for k in (-1, 1))
            slopes.append((hi - lo) / (2 * GAIN_STEP))
            print(f"seed {s}: build pinion / drawing {ratio:.4f} (the drawing's extension "
                  f"gain {ratio:.4f}); AR(11) mean |dx|, |dy| (mm):")
            t = res["true build"]
            for name, (dx, dy) in res.items():
                print(f"  {name:<18} {dx:7.3f} {dy:7.3f}   - true build {dx - t[0]:+.3f} "
                      f"{dy - t[1]:+.3f}")
            print(f"  d mean|dy| / d gain {slopes[-1]:+.2f} mm per unit gain "
                  f"({slopes[-1] * 0.01:+.3f} mm per 1 %)", flush=True)
    sign = ("every one > 0: a lower gain lowers mean |dy|" if all(v > 0 for v in slopes)
            else "not all of one sign")
    print(f"\nall {seeds} builds: d mean|dy| / d extension gain "
          f"{' '.join(f'{v:+.2f}' for v in slopes)} mm per unit gain ({sign})")
    print_cost(t0, c0)


if __name__ == "__main__":
    main()
