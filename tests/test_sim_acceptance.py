"""Acceptance checks of the simulator that need the other subsystems (sysid) or long runs,
the shipped recordings, and replay of a recorded motion."""

from pathlib import Path

import numpy as np
import pytest

from predict.motion import motion_from_spec
from sim.backend import SimConfig, make_sim
from sim.cli import main
from sim.runs import record_session, run_step
from stabilizer.session.reader import read_session
from stabilizer.vision.homography import apply_homography
from stabilizer.vision.tracker import SafeDetector
from sysid import identify

RECORDINGS = Path(__file__).resolve().parents[1] / "recordings"


@pytest.mark.parametrize("name, args", [
    ("step_pan_encoder.csv", ["--joint", "pan", "--amplitude", "0.2", "--sensor", "encoder"]),
    ("step_extension_camera.csv", ["--joint", "extension", "--amplitude", "1.0",
                                   "--sensor", "camera"]),
])
def test_shipped_step_csvs_regenerate_byte_identical(tmp_path, name, args):
    out = tmp_path / name
    assert main(["step", *args, "-o", str(out)]) == 0
    assert out.read_bytes() == (RECORDINGS / name).read_bytes()


def test_replay_recorded_session_motion():
    """The base can be driven by a recorded series: the shipped session's truth.csv."""
    session = read_session(RECORDINGS / "sim_motion_held")
    motion = motion_from_spec(str(RECORDINGS / "sim_motion_held"), 5.0, 0)
    t0 = session.truth["t"][0]
    sim = make_sim(SimConfig(motion=motion, camera="ideal", duration_s=5.0))
    frames = list(sim.camera.frames())
    truth_base = np.column_stack([session.truth["base_x"], session.truth["base_y"]])
    for f in frames[::10]:
        expected = np.array([np.interp(f.t_s + t0, session.truth["t"], truth_base[:, j])
                             for j in range(2)]) - truth_base[0]
        np.testing.assert_allclose(f.observation.base_xy_m, expected, atol=2e-3)


def test_frame_drops_are_seeded():
    def kept(seed):
        sim = make_sim(SimConfig(camera="ideal", duration_s=4.0, frame_drop_prob=0.2,
                                 seed=seed))
        return [f.index for f in sim.camera.frames()]
    a = kept(1)
    assert a == kept(1) and 60 < len(a) < 100 and a != list(range(len(a)))


@pytest.mark.slow
def test_camera_step_tau_d_with_sysid():
    enc = run_step("extension", 1.0, "encoder", 3.0, 0)
    dyn = identify(enc.t_s, enc.u, enc.y, delay=None)
    for seed in range(3):
        cam = run_step("extension", 1.0, "camera", 3.0, seed)
        m = identify(cam.t_s, cam.u, cam.y, dynamics=dyn, camera_rate_hz=26.0)
        assert abs(m.delay_s - 0.07648) < 0.008 and m.horizon_steps == 2


@pytest.mark.slow
def test_rendered_session_tags_found_within_a_millimetre(tmp_path):
    out = tmp_path / "s"
    record_session(out, SimConfig(seed=1, duration_s=15.0, blur=False), hold_motors=True,
                   step=None, force=False)
    s = read_session(out)
    h = s.meta.homography()
    det = SafeDetector(families="tag36h11")
    errs = []
    for f in s.frames():
        found = {d.tag_id: apply_homography(h, d.center - 0.5)[0] for d in det.detect(f.image)}
        assert set(found) == {0, 1}, f"frame {f.index}"
        errs.append(np.hypot(*(found[0] - [s.truth["base_x"][f.index],
                                           s.truth["base_y"][f.index]])))
        errs.append(np.hypot(*(found[1] - [s.truth["ee_x"][f.index],
                                           s.truth["ee_y"][f.index]])))
    assert np.median(errs) < 1e-3
