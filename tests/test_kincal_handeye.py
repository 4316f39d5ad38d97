"""kincal hand-eye registration: a known measurement-frame and probe transform is recovered
from paired frames, and the ipa data set's own registration files are read and solved."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sysid.kincal.data import DataError, load_ipa_handeye
from sysid.kincal.handeye import solve


def _frame(rotvec, t):
    out = np.eye(4)
    out[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    out[:3, 3] = t
    return out


def _pairs(n, noise_mm=0.0, noise_rad=0.0, seed=0):
    rng = np.random.default_rng(seed)
    x = _frame([0.3, -2.0, 0.7], [2500.0, -1000.0, -300.0])  # tracker <- base
    y = _frame([0.0, np.pi / 2, 0.0], [0.1, -0.2, 93.0])  # flange <- probe
    flange = np.stack([_frame(rng.normal(0, 1.0, 3), rng.uniform(-800, 800, 3))
                       for _ in range(n)])
    probe = x @ flange @ y
    for p in probe:
        p[:3, :3] = Rotation.from_rotvec(rng.normal(0, noise_rad, 3)).as_matrix() @ p[:3, :3]
        p[:3, 3] += rng.normal(0, noise_mm, 3)
    return x, y, flange, probe


def test_known_transforms_are_recovered_exactly_from_exact_frames():
    x, y, flange, probe = _pairs(25)
    he = solve(flange, probe)
    assert np.allclose(he.measurement_from_base, x, atol=1e-8)
    assert np.allclose(he.flange_from_probe, y, atol=1e-8)
    assert he.rms_mm < 1e-8 and he.rms_mrad < 1e-8
    pts = np.array([[100.0, 200.0, 300.0]])
    assert np.allclose(he.to_base(pts @ x[:3, :3].T + x[:3, 3]), pts)


def test_noisy_frames_give_the_transforms_within_the_noise():
    x, y, flange, probe = _pairs(25, noise_mm=0.02, noise_rad=2e-5, seed=1)
    he = solve(flange, probe)
    # a point 1.5 m from the base lands within a few noise levels
    p = np.array([[1500.0, 0.0, 0.0]])
    moved = p @ he.measurement_from_base[:3, :3].T + he.measurement_from_base[:3, 3]
    assert np.linalg.norm(moved - (p @ x[:3, :3].T + x[:3, 3])) < 0.1
    assert np.linalg.norm(he.flange_from_probe[:3, 3] - y[:3, 3]) < 0.1
    assert 0.01 < he.rms_mm < 0.05
    with pytest.raises(DataError):
        solve(flange[:2], probe[:2])


def test_the_data_sets_registration_files_are_read_and_solved(shared_data):
    for series, n in (("B", 25), ("D", 26)):
        h = load_ipa_handeye(shared_data / f"robot_accuracy/ipa/Series_{series}/"
                                           "calibration_handeye.csv")
        assert h.flange_mm.shape == (n, 4, 4) and h.probe_mm.shape == (n, 4, 4)
        he = solve(h.flange_mm, h.probe_mm)
        # the nominal controller poses carry the robot's own ~1 mm error: no better fit exists
        assert he.rms_mm < 1.0 and he.rms_mrad < 1.5
        # the probe sits about 93 mm out along the flange axis in both series
        assert 90 < np.linalg.norm(he.flange_from_probe[:3, 3]) < 96
