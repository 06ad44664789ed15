"""MujocoArm with the URDF's <inertial> data: body masses, centres and inertias against
Pinocchio's model of the same URDF, gravity torques against Pinocchio's, and a held pose."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

import selfmotion as sm

mujoco = pytest.importorskip("mujoco")

from selfmotion.mujoco_arm import (  # noqa: E402
    MujocoArm,
    PhysicsOptions,
    body_inertias,
    build_mjcf,
)

ROBOTS = Path("/work/shared/benchmarks/paths/robots")
PANDA = ROBOTS / "panda" / "panda_arm_hand_formatted.urdf"
FETCH = ROBOTS / "fetch" / "fetch_formatted.urdf"
THETA = np.array([0.1, -0.3, 0.2, -1.8, 0.1, 1.6, 0.3])
pytestmark = pytest.mark.skipif(not PANDA.exists(), reason="benchmark robots not present")


def _pin(path: Path) -> Any:
    pin = pytest.importorskip("pinocchio", reason="Pinocchio (extra 'peers') is not installed")
    return pin, pin.buildModelFromUrdf(str(path))


@pytest.mark.parametrize(
    ("path", "base", "tip", "locked"),
    [
        (PANDA, "panda_link0", "panda_hand", {}),
        (FETCH, "base_link", "gripper_link", {"torso_lift_joint": 0.0}),
    ],
)
def test_body_masses_centres_and_inertias_are_the_urdfs(
    path: Path, base: str, tip: str, locked: dict[str, float]
) -> None:
    """MuJoCo's body_mass, body_ipos and principal inertias equal Pinocchio's per-joint inertias
    (its fixed links merged into their joint's body, as ours are) to 1e-12."""
    _, model = _pin(path)
    chain = sm.Chain.from_urdf(path, base, tip, locked_joints=locked)
    mj = mujoco.MjModel.from_xml_string(build_mjcf(chain))
    worst = 0.0
    for i, name in enumerate(chain.joint_names):
        body = mj.body(f"link{i + 1}").id
        ref = model.inertias[model.getJointId(name)]
        moments = np.sort(np.linalg.eigvalsh(ref.inertia))
        worst = max(
            worst,
            abs(mj.body_mass[body] - ref.mass),
            float(np.abs(mj.body_ipos[body] - ref.lever).max()),
            float(np.abs(np.sort(mj.body_inertia[body]) - moments).max()),
        )
    masses = [round(float(mj.body_mass[mj.body(f"link{i + 1}").id]), 5) for i in range(chain.n)]
    print(f"{path.name}: body masses {masses} kg, worst difference to Pinocchio {worst:.1e}")
    assert worst < 1e-12
    assert {b.source for b in body_inertias(chain)} == {"urdf"}


def test_gravity_torques_are_pinocchios_and_the_arm_holds_its_pose() -> None:
    """At rest MuJoCo's bias force is Pinocchio's generalized gravity g(θ) for the URDF Panda
    (1e-9 N·m), different from the capsule estimate's; a stop command holds the pose for 2 s
    (< 1e-9 rad) with torques within the published limits and no saturation."""
    pin, model = _pin(PANDA)
    chain = sm.Chain.from_urdf(PANDA, "panda_link0", "panda_hand")
    arm = MujocoArm(chain, THETA)
    mujoco.mj_forward(arm.model, arm.data)
    bias = np.array(arm.data.qfrc_bias)
    # Pinocchio's model also has the two fingers, which the chain leaves out (their joints are
    # neither on the path nor locked): their 2 × 10.5 g are taken out of its model.
    for finger in ("panda_finger_joint1", "panda_finger_joint2"):
        model.inertias[model.getJointId(finger)] = pin.Inertia.Zero()
    q = pin.neutral(model)
    q[:7] = THETA
    g = pin.computeGeneralizedGravity(model, model.createData(), q)[:7]
    estimate = MujocoArm(chain, THETA, physics=PhysicsOptions(urdf_inertias=False))
    mujoco.mj_forward(estimate.model, estimate.data)
    print(f"g(θ) MuJoCo {bias.round(3)}, Pinocchio {g.round(3)}")
    print(f"capsule estimate {np.array(estimate.data.qfrc_bias).round(3)}")
    assert float(np.abs(bias - g).max()) < 1e-9
    assert float(np.abs(np.array(estimate.data.qfrc_bias) - g).max()) > 1.0
    arm.advance(2.0)
    drift = float(np.max(np.abs(arm.read().theta - THETA)))
    print(f"held 2 s: drift {drift:.2e} rad, torques {arm.torques.round(2)}")
    assert drift < 1e-9
    assert np.all(np.abs(arm.torques) <= arm.torque_limits)
    assert arm.torque_saturations == 0


def test_chains_without_urdf_inertias_keep_the_capsule_estimates() -> None:
    """A DH chain (no <inertial>) and urdf_inertias=False: every body from the capsule estimate,
    the same masses either way."""
    dh = sm.models.panda()
    assert {b.source for b in body_inertias(dh)} == {"capsule"}
    urdf = sm.Chain.from_urdf(PANDA, "panda_link0", "panda_hand")
    off = PhysicsOptions(urdf_inertias=False)
    assert {b.source for b in body_inertias(urdf, off)} == {"capsule"}
    a = mujoco.MjModel.from_xml_string(build_mjcf(urdf, off))
    print(f"capsule masses {a.body_mass.round(3)}")
    assert not np.allclose(a.body_mass[1:], [3, 3, 2, 2, 2, 1.5, 1.18393])
    with pytest.raises(sm.errors.InvalidInputError, match="urdf_inertias"):
        PhysicsOptions(urdf_inertias=1)  # type: ignore[arg-type]
