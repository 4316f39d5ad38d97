"""kincal chains: analytic Jacobian vs finite differences, conventions, nominal tables, and FK of
the logged UR10 joints vs the data set's commanded positions (docs/reference.md §9)."""

import json
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sysid.kincal import robots
from sysid.kincal.chain import fk, fk_frames, jacobians, rotation_jacobian
from sysid.kincal.data import load_ipa
from sysid.kincal.dh import Link, RobotTable, build_chain

SERIES_B = "robot_accuracy/ipa/Series_B/measurements_joint_configurations.csv"


def _fd_jacobians(chain, params, q, h=1e-6):
    """Central finite differences of fk with respect to params and q."""
    jp = np.zeros((len(q), 3, len(params)))
    for i in range(len(params)):
        d = np.zeros_like(params)
        d[i] = h
        jp[:, :, i] = (fk(chain, params + d, q) - fk(chain, params - d, q)) / (2 * h)
    jq = np.zeros((len(q), 3, q.shape[1]))
    for j in range(q.shape[1]):
        d = np.zeros_like(q)
        d[:, j] = h
        jq[:, :, j] = (fk(chain, params, q + d) - fk(chain, params, q - d)) / (2 * h)
    return jp, jq


@pytest.mark.parametrize("table", [robots.UR10, robots.KR4_R600, robots.WEARABLE])
@pytest.mark.parametrize("gravity", [False, True])
def test_jacobian_matches_finite_differences(table, gravity):
    chain = build_chain(table, gravity=gravity)
    rng = np.random.default_rng(1)
    params = chain.nominal + rng.normal(0, 1e-2, len(chain.nominal))
    if gravity:
        gi = [i for i, p in enumerate(chain.params) if p.group == "gravity"]
        params[gi] = 0.01
    q = rng.uniform(-2, 2, (7, chain.n_joints))
    _, jp, jq = jacobians(chain, params, q)
    fjp, fjq = _fd_jacobians(chain, params, q)
    assert np.allclose(jp, fjp, atol=2e-5 * np.abs(fjp).max())
    assert np.allclose(jq, fjq, atol=2e-5 * np.abs(fjq).max())


def test_rotation_jacobian_matches_finite_differences():
    # d omega / d params against the rotation vector of R(p + h e_i) R(p - h e_i)^T / 2h, with
    # gravity, harmonics and the tool rotation in the chain
    chain = build_chain(robots.UR10, gravity=True, harmonics=2, tool_rotation=True)
    rng = np.random.default_rng(2)
    params = chain.nominal + rng.normal(0, 1e-2, len(chain.nominal))
    q = rng.uniform(-2, 2, (5, chain.n_joints))
    r, jw = rotation_jacobian(chain, params, q)
    assert np.allclose(r, fk_frames(chain, params, q)[:, :3, :3])
    h = 1e-6
    for i in range(len(params)):
        d = np.zeros_like(params)
        d[i] = h
        plus = fk_frames(chain, params + d, q)[:, :3, :3]
        minus = fk_frames(chain, params - d, q)[:, :3, :3]
        fd = Rotation.from_matrix(plus @ minus.transpose(0, 2, 1)).as_rotvec() / (2 * h)
        assert np.allclose(jw[:, :, i], fd, atol=1e-6), chain.names[i]
    # the tool rotation turns the frame, not the point
    tool_r = [chain.names.index(f"tool_r{a}") for a in "xyz"]
    _, jp, _ = jacobians(chain, params, q)
    assert np.abs(jp[:, :, tool_r]).max() < 1e-12


def test_mdh_chain_jacobian_and_planar_two_link():
    # modified DH (the MDH calibration study): Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i);
    # a planar 2R arm with a tool 100 mm along the last x: x = 300 c1 + 100 c12,
    # y = 300 s1 + 100 s12
    table = RobotTable("planar", "mdh", (Link(0, 0, 0, 0), Link(300, 0, 0, 0)), (100, 0, 0))
    chain = build_chain(table, base=False)
    q = np.array([[0.3, -0.7], [1.2, 0.4]])
    p = fk(chain, chain.nominal, q)
    expect_x = 300 * np.cos(q[:, 0]) + 100 * np.cos(q.sum(1))
    expect_y = 300 * np.sin(q[:, 0]) + 100 * np.sin(q.sum(1))
    assert np.allclose(p[:, 0], expect_x) and np.allclose(p[:, 1], expect_y)
    assert any(n.startswith("beta") for n in chain.names)  # parallel axes get Hayati's beta
    params = chain.nominal + 1e-3
    _, jp, _ = jacobians(chain, params, q)
    fjp, _ = _fd_jacobians(chain, params, q)
    assert np.allclose(jp, fjp, atol=1e-5 * np.abs(fjp).max())


PAPER_TABLE1_M = (
    # (d (m), a (m), alpha (rad)) of the paper's Table 1, typed from the paper for this oracle;
    # theta is the joint variable except DoF-3 (theta = 180 deg, d = d3)
    (-0.08, 0.0, math.pi / 2),     # DoF-1 pan
    (0.0, 0.0, math.pi / 2),       # DoF-2 pitch
    (None, 0.0, 0.0),              # DoF-3 prismatic
    (0.045, 0.0, math.pi / 2),     # DoF-4 wrist rotation
    (0.0, 0.0, math.pi / 2),       # DoF-5 wrist pitch
    (0.0, 0.135, 0.0),             # end-effector
)


def _dh_oracle(theta1, theta2, d3, theta4, theta5) -> np.ndarray:
    """An independent DH forward kinematics of the paper's Table 1 (metres): the product of
    the textbook link matrices Rz(theta) Tz(d) Tx(a) Rx(alpha), written out."""
    pose = np.eye(4)
    thetas = (theta1, theta2, math.pi, theta4, theta5, 0.0)
    for theta, (d, a, alpha) in zip(thetas, PAPER_TABLE1_M, strict=True):
        d = d3 if d is None else d
        ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
        pose = pose @ np.array([[ct, -st * ca, st * sa, a * ct],
                                [st, ct * ca, -ct * sa, a * st],
                                [0.0, sa, ca, d],
                                [0.0, 0.0, 0.0, 1.0]])
    return pose


def test_wearable_chain_matches_an_independent_dh_of_paper_table1():
    chain = build_chain(robots.WEARABLE, base=False)
    rng = np.random.default_rng(2)
    for _ in range(5):
        t1, t2, t4, t5 = rng.uniform(-1.5, 1.5, 4)
        d3 = rng.uniform(0.33, 0.45)
        ref = _dh_oracle(t1, t2, d3, t4, t5)[:3, 3] * 1e3
        got = fk(chain, chain.nominal, np.array([[t1, t2, d3 * 1e3, t4, t5]]))[0]
        assert np.allclose(got, ref, atol=1e-9)
    planar = build_chain(robots.WEARABLE_PAN_EXT, base=False)
    got = fk(planar, planar.nominal, np.array([[0.4, 400.0]]))[0]
    ref = _dh_oracle(0.4, math.pi / 2, 0.4, 0.0, math.pi / 2)[:3, 3] * 1e3
    assert np.allclose(got, ref, atol=1e-9)
    # the level arm with a straight wrist: 0.4 m + d4 + a6 = 0.58 m from the pan axis, d1 down
    np.testing.assert_allclose(ref, [580 * math.cos(0.4), 580 * math.sin(0.4), -80.0],
                               atol=1e-9)


def test_fk_frames_position_equals_fk():
    chain = build_chain(robots.UR5)
    q = np.random.default_rng(3).uniform(-3, 3, (4, 6))
    frames = fk_frames(chain, chain.nominal, q)
    assert np.allclose(frames[:, :3, 3], fk(chain, chain.nominal, q))
    r = frames[:, :3, :3]
    assert np.allclose(r @ np.swapaxes(r, 1, 2), np.eye(3), atol=1e-12)


def test_robot_json_round_trip(tmp_path):
    path = tmp_path / "arm.json"
    path.write_text(json.dumps(robots.table_to_dict(robots.KR4_R600)))
    table = robots.load_robot(str(path))
    q = np.random.default_rng(4).uniform(-1, 1, (3, 6))
    a, b = build_chain(table), build_chain(robots.KR4_R600)
    assert np.allclose(fk(a, a.nominal, q), fk(b, b.nominal, q))
    path.write_text('{"links": [{"joint": "X"}]}')
    with pytest.raises(robots.RobotFileError):
        robots.load_robot(str(path))


def test_nominal_fk_reproduces_the_commanded_positions(shared_data):
    # docs/reference.md §9: FK of the logged joints (ur_kin.cpp table + 109 mm probe) gives the
    # commanded positions of series B to a median of about 0.09 mm
    poses = load_ipa(shared_data / SERIES_B)
    chain = build_chain(robots.UR10)
    err = np.linalg.norm(fk(chain, chain.nominal, poses.q) - poses.goal_mm, axis=1)
    assert len(poses) == 1495
    assert np.median(err) <= 0.1


@pytest.mark.parametrize("gravity", [False, True])
def test_compiled_chain_equals_the_general_one(gravity):
    from sysid.kincal.compiled_chain import compile_chain
    chain = build_chain(robots.UR10, gravity=gravity).with_base0(np.eye(4))
    rng = np.random.default_rng(5)
    params = chain.nominal + rng.normal(0, 1e-2, len(chain.nominal))
    q = rng.uniform(-2, 2, (6, 6))
    p, jq = compile_chain(chain, params).position_and_jacobian(q)
    p0, _, jq0 = jacobians(chain, params, q)
    assert np.allclose(p, p0, atol=1e-9)
    if not gravity:  # with gravity the deflections' joint dependence is left out (documented)
        assert np.allclose(jq, jq0, atol=1e-9)
