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
