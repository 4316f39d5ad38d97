"""Real Vicon elbow recordings (../shared/data/motion/vicon_arm, marker centelbow, plane X-Z,
resampled to 26 Hz), leave one recording out: prediction pays on arm raises, and on shrugs
the chosen method knows when it does not."""

import numpy as np
import pytest

from predict import PREDICTORS
from predict.analysis import leave_one_out
from predict.io import read_motion, resample

RATE = 26.0


@pytest.fixture(scope="module")
def recordings(shared_data):
    folder = shared_data / "motion" / "vicon_arm"
    recs = {}
    for f in sorted(folder.glob("*.trc")):
        m = resample(read_motion(f, "centelbow"), RATE)
        recs[f.stem] = (m.t_s, m.xy_m)
    assert {"ABD02", "ABD21", "FLX01", "FLX02", "SHRUG03", "SHRUG21"} <= set(recs)
    return recs


def test_trc_reader_units_and_plane(shared_data):
    m = read_motion(shared_data / "motion" / "vicon_arm" / "ABD02.trc", "centelbow")
    assert m.rate_hz == pytest.approx(100.0)
    # first frame: centelbow X, Y, Z = -135.362, -251.83, 187.942 mm (Y vertical: dropped)
    np.testing.assert_allclose(m.xy_m[0], [-0.135362, 0.187942])
    r = resample(m, RATE)
    assert r.rate_hz == pytest.approx(RATE) and not r.warnings


@pytest.mark.slow
def test_arm_raises_best_method_halves_hold(recordings):
    recs = {n: v for n, v in recordings.items() if n.startswith(("ABD", "FLX"))}
    r = leave_one_out(recs, RATE, 2, [m for m in PREDICTORS if m != "hold"])
    s = r["stats"]
    assert all(v["finite"] for v in s.values())
    best = min((m for m in s if m not in ("hold", "chosen")),
               key=lambda m: s[m]["mae_x_cm"] + s[m]["mae_y_cm"])
    assert s[best]["ratio_x"] <= 0.5 and s[best]["ratio_y"] <= 0.5, s[best]
    # the method chosen per fold on training data alone does as well
    assert s["chosen"]["ratio_x"] <= 0.5 and s["chosen"]["ratio_y"] <= 0.5, s["chosen"]


@pytest.mark.slow
def test_shrugs_chosen_method_not_worse_than_hold(recordings):
    recs = {n: v for n, v in recordings.items() if n.startswith("SHRUG")}
    r = leave_one_out(recs, RATE, 2, [m for m in PREDICTORS if m != "hold"])
    s = r["stats"]
    assert all(v["finite"] for v in s.values())
    assert s["chosen"]["ratio_x"] <= 1.05 and s["chosen"]["ratio_y"] <= 1.05, r["chosen"]
