"""kincal data: the ipa loader (formats, units, grid groups) and the q..xyz CSV loader."""

import numpy as np
import pytest

from clikit import BadInput
from sysid.kincal.data import DataError, check_units, load_csv, load_ipa, split

SERIES = "robot_accuracy/ipa/Series_{}"


def test_ipa_series_load_with_units_and_grid_points(shared_data):
    a = load_ipa(shared_data / SERIES.format("A") / "measurements_grid.csv")
    d = load_ipa(shared_data / SERIES.format("D") / "measurements_iso_cubes.csv")
    assert (len(a), len(d)) == (11911, 632)  # docs/reference.md §9
    # joints in rad, commanded positions converted from m to mm, tracker points in mm
    assert np.abs(a.q).max() < 2 * np.pi
    assert 200 < np.linalg.norm(a.goal_mm, axis=1).mean() < 1500
    assert np.abs(a.xyz_mm).max() > 1000
    # series A repeats grid points with ~19 orientations each: grouped splits must not leak
    n_points = len(np.unique(a.groups))
    assert 15 < len(a) / n_points < 25
    train, test = split(a, "grouped:0.5", 0)
    assert not set(a.groups[train]) & set(a.groups[test])
    assert d.std_mm is not None and d.std_mm.shape == (632, 3) and d.std_mm.max() < 0.1


def test_ipa_probe_orientation_is_intrinsic_xyz(shared_data):
    # docs/reference.md §9 / the data set's dataset.py: the measured probe frame is the tool
    # frame of the nominal chain turned by one constant mounting rotation (to about 1.5 mrad,
    # the nominal model's own error); a wrong Euler convention spreads it by hundreds of mrad
    from scipy.spatial.transform import Rotation

    from sysid.kincal import robots
    from sysid.kincal.chain import fk_frames
    from sysid.kincal.chain_fit import registered_chain, rotation_residual_rad, tool_alignment

    d = load_ipa(shared_data / SERIES.format("D") / "measurements_iso_cubes.csv")
    assert d.rot.shape == (632, 3, 3)
    chain = registered_chain(robots.UR10, d)
    m = tool_alignment(chain, chain.nominal, d.q, d.rot)
    tool = fk_frames(chain, chain.nominal, d.q)[:, :3, :3]
    spread = np.linalg.norm(rotation_residual_rad(tool @ m, d.rot), axis=1)
    assert np.median(spread) < 3e-3
    # the probe is mounted turned by about -90 degrees about the flange z (Trafo_TM_F_init)
    assert abs(abs(Rotation.from_matrix(m).magnitude()) - np.pi / 2) < 0.05
    assert d.take([0, 5]).rot.shape == (2, 3, 3)


def test_csv_loader_and_unit_checks(tmp_path):
    q = np.random.default_rng(0).uniform(-1, 1, (20, 2))
    xyz = np.column_stack([500 * np.cos(q[:, 0]), 500 * np.sin(q[:, 0]), 100 * q[:, 1]])
    path = tmp_path / "p.csv"
    path.write_text("q1,q2,x,y,z\n" + "\n".join(",".join(map(str, r))
                                                for r in np.column_stack([q, xyz])))
    poses = load_csv(path, 2)
    assert poses.q.shape == (20, 2) and np.allclose(poses.xyz_mm, xyz)
    check_units(poses, xyz, np.array([True, True]))
    metres = type(poses)(poses.q, poses.xyz_mm / 1000, poses.groups, "m")
    with pytest.raises(DataError, match="metres"):
        check_units(metres, xyz, np.array([True, True]))
    with pytest.raises(BadInput, match="missing column"):
        load_csv(path, 3)
