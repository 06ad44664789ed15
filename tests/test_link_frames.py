"""Link frames kept by the URDF reader and locked joints: against Pinocchio on the benchmark's
Panda and Fetch URDFs (every frame by name), and the errors for bad locked joints."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

import selfmotion as sm
from selfmotion.errors import ModelError

ROBOTS = Path("/work/shared/benchmarks/paths/robots")
PANDA = ROBOTS / "panda" / "panda_arm_hand_formatted.urdf"
FETCH = ROBOTS / "fetch" / "fetch_formatted.urdf"
HEAD = {"head_pan_joint": 0.0, "head_tilt_joint": 0.0}

needs_data = pytest.mark.skipif(not PANDA.exists(), reason="benchmark robots not present")


def _pin_frames(path: Path, chain: sm.Chain, theta: np.ndarray, fixed: dict[str, float]) -> Any:
    """Pinocchio's placement of every chain link at θ (chain joints) and ``fixed`` (others)."""
    pin = pytest.importorskip("pinocchio", reason="Pinocchio (extra 'peers') is not installed")
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    q = pin.neutral(model)
    values = dict(zip(chain.joint_names, theta, strict=True)) | fixed
    for name, value in values.items():
        joint = model.joints[model.getJointId(name)]
        if joint.nq == 2:  # continuous: (cos, sin)
            q[joint.idx_q : joint.idx_q + 2] = np.cos(value), np.sin(value)
        else:
            q[joint.idx_q] = value
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    base = data.oMf[model.getFrameId(chain.links[0].name)].homogeneous
    inv = np.linalg.inv(base)
    return {
        link.name: inv @ data.oMf[model.getFrameId(link.name)].homogeneous for link in chain.links
    }


@needs_data
@pytest.mark.parametrize(
    ("path", "base", "tip", "locked"),
    [
        (PANDA, "panda_link0", "panda_hand", {}),
        (PANDA, "panda_link0", "panda_hand", {"panda_finger_joint1": 0.03}),
        (FETCH, "base_link", "gripper_link", {"torso_lift_joint": 0.0} | HEAD),
        (FETCH, "base_link", "gripper_link", {"torso_lift_joint": 0.2, "head_pan_joint": 0.4}),
        (FETCH, "base_link", "gripper_link", HEAD),
    ],
)
def test_link_poses_match_pinocchio_by_name(
    path: Path, base: str, tip: str, locked: dict[str, float]
) -> None:
    """Every kept link frame (fixed links, links behind locked joints) equals Pinocchio's frame
    of the same name at random configurations, to 1e-12 m; the hand equals chain.fk."""
    chain = sm.Chain.from_urdf(path, base, tip, locked_joints=locked)
    rng = np.random.default_rng(3)
    theta = chain.random_configurations(5, rng)
    poses = chain.link_poses(theta)
    assert set(poses) == set(chain.link_names)
    worst = 0.0
    for b in range(theta.shape[0]):
        ref = _pin_frames(path, chain, theta[b], locked)
        for name, T in ref.items():
            worst = max(worst, float(np.abs(poses[name][b] - T).max()))
    np.testing.assert_allclose(poses[tip], chain.fk(theta), atol=1e-12)
    print(f"{path.name} locked={locked}: n={chain.n}, {len(poses)} links, max |ΔT| = {worst:.1e}")
    assert worst < 1e-12


@needs_data
def test_locked_joints_set_the_joint_count_and_keep_the_links_behind_them() -> None:
    """The Fetch with its torso locked has 7 joints, without 8; a movable off-path joint that is
    not locked drops the links behind it (the head), locking it keeps them."""
    arm = sm.Chain.from_urdf(
        FETCH, "base_link", "gripper_link", locked_joints={"torso_lift_joint": 0}
    )
    full = sm.Chain.from_urdf(FETCH, "base_link", "gripper_link", locked_joints=HEAD)
    print(arm.n, full.n, full.joint_names[0])
    assert (arm.n, full.n) == (7, 8)
    assert full.joint_names[0] == "torso_lift_joint"
    assert "head_pan_link" not in arm.link_names
    assert {"head_pan_link", "head_tilt_link", "torso_fixed_link"} <= set(full.link_names)
    # The same arm with the torso locked at 0.2 m: the hand rises by 0.2 m.
    up = sm.Chain.from_urdf(
        FETCH, "base_link", "gripper_link", locked_joints={"torso_lift_joint": 0.2}
    )
    theta = np.zeros(7)
    dz = up.fk(theta)[2, 3] - arm.fk(theta)[2, 3]
    print(f"torso 0.2 m: hand dz = {dz:.12f}")
    assert abs(dz - 0.2) < 1e-12


@needs_data
def test_a_locked_finger_makes_a_finger_tip_allowed() -> None:
    """A tip below a gripper joint is refused unless that joint is locked; locked, its value moves
    the tip along the finger's axis."""
    with pytest.raises(ModelError, match="gripper"):
        sm.Chain.from_urdf(PANDA, "panda_link0", "panda_leftfinger")
    a = sm.Chain.from_urdf(
        PANDA, "panda_link0", "panda_leftfinger", locked_joints={"panda_finger_joint1": 0.0}
    )
    b = sm.Chain.from_urdf(
        PANDA, "panda_link0", "panda_leftfinger", locked_joints={"panda_finger_joint1": 0.04}
    )
    theta = np.zeros(7)
    moved = float(np.linalg.norm(b.fk(theta)[:3, 3] - a.fk(theta)[:3, 3]))
    print(f"finger 0.04 m: tip moved {moved:.12f} m")
    assert a.n == 7 and abs(moved - 0.04) < 1e-12


@needs_data
@pytest.mark.parametrize(
    ("locked", "message"),
    [
        ({"no_such_joint": 0.0}, "not a joint of the URDF"),
        ({"panda_joint8": 0.0}, "fixed joint"),
        ({"panda_joint4": 0.0}, r"outside the joint's limits \[-3.0718, -0.0698\]"),
        ({"panda_finger_joint1": 0.05}, "outside the joint's limits"),
        ({"panda_joint1": float("nan")}, "outside the joint's limits"),
        ({"panda_joint1": "0"}, "must be a number"),
        ({"panda_joint1": True}, "must be a number"),
    ],
)
def test_bad_locked_joints_are_refused(locked: dict[str, Any], message: str) -> None:
    """Unknown names, fixed joints, values outside the limits or not numbers: ModelError."""
    with pytest.raises(ModelError, match=message) as info:
        sm.Chain.from_urdf(PANDA, "panda_link0", "panda_hand", locked_joints=locked)
    print(info.value)


@needs_data
def test_locking_every_joint_leaves_no_chain() -> None:
    """A path whose every movable joint is locked has no joint: ModelError."""
    locked = {f"panda_joint{i}": 0.0 for i in (1, 2, 3, 5, 6, 7)} | {"panda_joint4": -1.0}
    with pytest.raises(ModelError, match="no movable joint"):
        sm.Chain.from_urdf(PANDA, "panda_link0", "panda_hand", locked_joints=locked)


def test_chains_not_from_a_urdf_have_base_link_and_tool_frames() -> None:
    """A DH chain's links are base, link1 … linkn (the U_i) and tool (= fk); one configuration
    gives (1, 4, 4) arrays."""
    arm = sm.models.panda()
    theta = np.linspace(-0.5, 0.5, arm.n)
    poses = arm.link_poses(theta)
    U = arm.partial_products(theta)
    assert list(poses) == ["base", *[f"link{i + 1}" for i in range(arm.n)], "tool"]
    assert poses["tool"].shape == (1, 4, 4)
    np.testing.assert_allclose(poses["tool"][0], arm.fk(theta), atol=1e-14)
    for i in range(arm.n):
        np.testing.assert_allclose(poses[f"link{i + 1}"][0], U[i], atol=1e-14)
    np.testing.assert_array_equal(poses["base"][0], np.eye(4))
    with pytest.raises(sm.errors.InvalidInputError, match="not a link"):
        arm.link("panda_hand")


def test_with_limits_keeps_the_links() -> None:
    """with_limits copies the link frames."""
    arm = sm.models.panda()
    other = arm.with_limits(position_limits=np.tile([-1.0, 1.0], (arm.n, 1)))
    assert other.links is arm.links
