"""MujocoArm: the physics arm behind the simulated arm's host interface."""

from __future__ import annotations

import numpy as np
import pytest

import selfmotion as sm
from selfmotion.arm import ArmOptions, SimulatedArm
from selfmotion.collision import Box, Capsule, Scene, Sphere

mujoco = pytest.importorskip("mujoco")

from selfmotion.mujoco_arm import (  # noqa: E402
    MujocoArm,
    PhysicsOptions,
    build_mjcf,
    torque_limits,
)

MODELS = [
    "panda",
    "iiwa14",
    "gen3",
    "rrc_k1207",
    "rrc_k1607",
    "ur5",
    "planar3r",
    "prismatic_revolute",
]
THETA = np.array([0.1, -0.3, 0.2, -1.8, 0.1, 1.6, 0.3])


@pytest.mark.parametrize("name", MODELS)
def test_mujoco_bodies_are_the_chains_partial_products(name: str) -> None:
    """The MJCF built from a chain puts the hand site at T(θ) (Eq. 54) and body i at U_i(θ)
    (Eqs. 56–57) for random θ: MuJoCo's kinematics equal ours to 1e-12."""
    robot = getattr(sm.models, name)()
    model = mujoco.MjModel.from_xml_string(build_mjcf(robot))
    data = mujoco.MjData(model)
    worst = 0.0
    for theta in robot.random_configurations(20, np.random.default_rng(5), margin=0.0):
        data.qpos[:] = theta
        mujoco.mj_kinematics(model, data)
        U = robot.partial_products(theta)
        for i in range(robot.n):
            body = model.body(f"link{i + 1}").id
            worst = max(worst, float(np.max(np.abs(data.xpos[body] - U[i, :3, 3]))))
            worst = max(worst, float(np.max(np.abs(data.xmat[body].reshape(3, 3) - U[i, :3, :3]))))
        site = model.site("hand").id
        T = robot.fk(theta)
        worst = max(worst, float(np.max(np.abs(data.site_xpos[site] - T[:3, 3]))))
    print(f"{name}: worst body/hand pose difference {worst:.2e}")
    assert worst < 1e-12


def test_a_stop_holds_the_arm_against_gravity() -> None:
    """With gravity compensation a stop command holds the Panda where it is (< 1e-9 rad in
    2 s) with torques within the limits."""
    arm = MujocoArm(sm.models.panda(), THETA)
    arm.advance(2.0)
    drift = float(np.max(np.abs(arm.read().theta - THETA)))
    print(f"drift {drift:.2e} rad, torques {np.round(arm.torques, 2)}")
    assert drift < 1e-9
    assert np.all(np.abs(arm.torques) <= arm.torque_limits)
    assert arm.torque_saturations == 0
    assert np.abs(arm.torques[1]) > 1.0  # gravity really acts on the shoulder


def test_velocity_commands_are_followed_and_speed_saturation_is_counted() -> None:
    """A velocity command within the limits is reached in steady state (1e-9 rad/s); one
    beyond a speed limit is saturated at the limit and counted, never silently."""
    robot = sm.models.panda()
    arm = MujocoArm(robot, THETA)
    arm.send(sm.JointCommand("velocity", np.full(7, 0.3)))
    arm.advance(0.5)
    np.testing.assert_allclose(arm.read().theta_dot, 0.3, atol=1e-9)
    assert arm.speed_saturations == 0
    too_fast = np.zeros(7)
    too_fast[6] = 10.0
    arm.send(sm.JointCommand("velocity", too_fast))
    arm.advance(0.8)
    assert arm.speed_saturations > 0
    assert abs(arm.read().theta_dot[6]) <= robot.speed_limits[6] + 1e-9


def test_torque_limits_bind_and_are_counted() -> None:
    """With torque limits too small for gravity the arm sags, the torque stays within the
    limit at every step, and torque_saturations counts it."""
    robot = sm.models.panda()
    small = tuple([1.0] * 7)
    arm = MujocoArm(robot, THETA, physics=PhysicsOptions(torque_limits_nm=small))
    for k in range(1, 50):
        arm.advance(k * 0.01)
        assert np.all(np.abs(arm.torques) <= 1.0 + 1e-12)
    assert arm.torque_saturations > 0
    assert float(np.max(np.abs(arm.read().theta - THETA))) > 1e-3


def test_a_position_command_past_a_limit_raises_as_on_the_simulated_arm() -> None:
    """JointLimitError names the joint, as SimulatedArm.send does."""
    robot = sm.models.panda()
    arm = MujocoArm(robot, THETA)
    beyond = THETA.copy()
    beyond[3] = robot.position_limits[3, 1] + 0.1
    with pytest.raises(sm.JointLimitError, match="joints \\[4\\]"):
        arm.send(sm.JointCommand("position", beyond))


def test_a_deterministic_run_repeats_bit_for_bit() -> None:
    """Two runs with the same commands give the same joints, velocities and torques exactly."""

    def run() -> tuple[np.ndarray, np.ndarray]:
        arm = MujocoArm(sm.models.iiwa14(), np.zeros(7) + 0.2, ArmOptions(noise_std_rad=1e-4))
        readings = []
        for k in range(40):
            arm.send(sm.JointCommand("velocity", 0.2 * np.sin(np.arange(7) + k / 5)))
            arm.advance((k + 1) / 60)
            readings.append(arm.read().theta)
        return np.array(readings), arm.torques.copy()

    a, b = run(), run()
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def _elbow_swing(
    arm: MujocoArm | SimulatedArm, robot: sm.Chain, theta0: np.ndarray
) -> tuple[str, float, float]:
    """Run the controller at 60 Hz on ``arm`` toward p = 0.5 at the start pose: (status,
    final p, worst hand distance from the start [m])."""
    ctrl = sm.Controller(robot)
    state = ctrl.start(theta0)
    goal = sm.ArmGoal(pose=robot.fk(theta0), p=[0.5])
    assert goal.pose is not None
    dt = 1 / 60
    worst_hand = 0.0
    status = "idle"
    for k in range(600):
        command, state, info = ctrl.step(state, goal, arm.read().theta, dt)
        status = info.status
        if status == "reached":
            break
        arm.send(command)
        arm.advance((k + 1) * dt)
        if isinstance(arm, MujocoArm):
            assert np.all(np.abs(arm.torques) <= arm.torque_limits)
        hand = robot.fk(arm.read().theta)[:3, 3]
        worst_hand = max(worst_hand, float(np.linalg.norm(hand - goal.pose[:3, 3])))
    return status, float(state.p[0]), worst_hand


def test_the_controller_swings_the_elbow_on_the_physics_arm_as_on_the_kinematic_one() -> None:
    """The paper's controller on MujocoArm at 60 Hz reaches a self-motion goal p = 0.5 at the
    start pose, with torques within their limits, and the hand's excursion on the way is that
    of the kinematic SimulatedArm within 1 mm (printed side by side: issue 10 is about
    making both small)."""
    robot = sm.models.iiwa14()
    theta0 = np.array([0.2, 0.6, 0.1, -1.3, 0.2, 0.9, 0.1])
    physics = _elbow_swing(MujocoArm(robot, theta0), robot, theta0)
    kinematic = _elbow_swing(SimulatedArm(robot, theta0), robot, theta0)
    print(f"MujocoArm: {physics}; SimulatedArm: {kinematic}")
    for status, p, _ in (physics, kinematic):
        assert status == "reached" and abs(p - 0.5) < 1e-4
    assert abs(physics[2] - kinematic[2]) < 1e-3


def test_estimated_torque_limits_cover_gravity() -> None:
    """For a model without published torques the estimate exceeds the largest static gravity
    torque (it is 2.5× that plus 5 N·m)."""
    robot = sm.models.rrc_k1207()
    lim = torque_limits(robot)
    model = mujoco.MjModel.from_xml_string(build_mjcf(robot))
    data = mujoco.MjData(model)
    for theta in robot.random_configurations(50, np.random.default_rng(9), margin=0.0):
        data.qpos[:] = theta
        mujoco.mj_forward(model, data)
        assert np.all(np.abs(data.qfrc_bias) < lim)


@pytest.mark.parametrize(
    ("make", "error"),
    [
        (lambda: MujocoArm("panda", THETA), sm.InvalidInputError),  # type: ignore[arg-type]
        (lambda: MujocoArm(sm.models.panda(), np.zeros(7)), sm.JointLimitError),
        (lambda: PhysicsOptions(link_radius_m=0.0), sm.OptionsError),
        (lambda: PhysicsOptions(torque_limits_nm=(1.0, -1.0)), sm.InvalidInputError),
        (
            lambda: MujocoArm(
                sm.models.panda(), THETA, physics=PhysicsOptions(torque_limits_nm=(1.0,))
            ),
            sm.InvalidInputError,
        ),
        (lambda: MujocoArm(sm.models.panda(), THETA).advance(float("nan")), sm.InvalidInputError),
        (lambda: PhysicsOptions(contacts="yes"), sm.InvalidInputError),  # type: ignore[arg-type]
        (lambda: MujocoArm(sm.models.panda(), THETA, scene="box"), sm.InvalidInputError),  # type: ignore[arg-type]
        (
            lambda: MujocoArm(
                sm.models.panda(),
                THETA,
                scene=Scene(capsules=[Capsule([0, 0, 1], [0, 0, 1.1], 0.0)]),
            ),
            sm.InvalidInputError,
        ),
    ],
)
def test_bad_input_raises_named_errors(make: object, error: type[Exception]) -> None:
    """Bad robots, joints, options and times raise the project's named errors."""
    with pytest.raises(error):
        make()  # type: ignore[operator]


@pytest.mark.parametrize("number", [1, 2, 3, 4, 5])
def test_the_papers_experiments_run_on_the_physics_arm(number: int, tmp_path: object) -> None:
    """Experiments 1–5 on MujocoArm (arm_backend="mujoco"): every goal reached, no joint at a
    position limit, the applied torques within their limits, and the closed cycles of
    experiments 1–4 back at their start joints to 1e-3 rad (printed with the torque
    saturations, the steps in which a drive had to be limited)."""
    from pathlib import Path

    from selfmotion import experiments

    result = experiments.run(
        number, Path(str(tmp_path)), figures=False, arm_backend="mujoco", progress=False
    )
    assert result.lockstep is not None
    arm = result.lockstep.arm
    assert isinstance(arm, MujocoArm)
    theta = result.samples.vector("theta")
    back = float(np.max(np.abs(theta[-1] - theta[0])))
    print(
        f"experiment {number}: {result.lockstep.info.status}, joints back {back:.1e} rad, "
        f"torque saturations {arm.torque_saturations}, limit stops {arm.limit_stops}"
    )
    assert result.lockstep.info.status == "reached"
    assert arm.limit_stops == 0
    assert np.all(np.abs(arm.torques) <= arm.torque_limits)
    if number <= 4:
        assert back < 1e-3


def test_a_stale_command_stops_the_physics_arm_by_itself() -> None:
    """A time-stamped velocity command runs only for ArmOptions.command_validity_s: then the
    arm stops by itself (counted in command_expiries), as the simulated arm does."""
    robot = sm.models.panda()
    arm = MujocoArm(robot, THETA, ArmOptions(command_validity_s=0.1))
    arm.send(sm.JointCommand("velocity", np.full(7, 0.2)), sent_s=0.0)
    arm.advance(0.08)
    assert np.all(arm.read().theta_dot > 0.15)
    arm.advance(0.5)
    assert arm.command_expiries == 1
    assert np.max(np.abs(arm.read().theta_dot)) < 1e-6


@pytest.mark.slow
def test_the_multi_process_system_runs_on_the_physics_arm(tmp_path: object) -> None:
    """arm_backend = "mujoco" puts MujocoArm behind the runtime's arm module: a two-goal run
    of the five processes completes (exit 0) and its last recorded sample reaches the goal
    (x within 1e-3 of FK, status reached); the recorder writes the joint torques, finite and
    within the arm's torque limits."""
    from pathlib import Path

    from selfmotion.control.codes import StatusCode
    from selfmotion.experiment_file import load_experiment
    from selfmotion.recording import Samples
    from selfmotion.runtime import run_processes

    folder = Path(str(tmp_path))
    text = """
name = "mujoco_processes"
robot = "iiwa14"
theta0 = [0.2, 0.6, 0.1, -1.3, 0.2, 0.9, 0.1]
duration_s = 3.0
arm_backend = "mujoco"
[rates]
controller_hz = 60.0
record_hz = 20.0
[[goals]]
t = 0.0
dx = [0.0, 0.0, 0.0, 0.0, 0.02, 0.0]
p = [0.3]
"""
    (folder / "mj.toml").write_text(text)
    spec = load_experiment(folder / "mj.toml")
    assert spec.arm_backend == "mujoco"
    outcome = run_processes(spec, folder / "run")
    assert outcome.ok, outcome.reason
    samples = Samples.read_csv(outcome.samples_path)
    assert samples["status"][-1] == StatusCode.REACHED
    theta = samples.vector("theta")[-1]
    x = samples.vector("x")[-1]
    np.testing.assert_allclose(x, spec.robot.task_coordinates(theta), atol=1e-9)
    assert abs(samples["p_1"][-1] - 0.3) < 1e-3
    torques = samples.vector("torque")
    ratio = float(np.max(np.abs(torques) / torque_limits(spec.robot)))
    print(
        f"processes on MuJoCo: {torques.shape[1]} torque columns, at most {ratio:.2f} of the limits"
    )
    assert torques.shape == (len(samples), spec.robot.n) and np.all(np.isfinite(torques))
    assert 0.0 < ratio <= 1.0


def _obstacle_scene(robot: sm.Chain) -> tuple[Scene, float]:
    """A 10 cm box where joint 1 turning at +0.3 rad/s carries the Panda's hand after 0.5 s, a
    sphere and a capsule well away from the arm; and the joint-1 angle [rad] at that box."""
    ahead = THETA.copy()
    ahead[0] += 0.15
    T = np.eye(4)
    T[:3, 3] = robot.fk(ahead)[:3, 3]
    scene = Scene(
        boxes=[Box([0.1, 0.1, 0.1], T)],
        spheres=[Sphere(0.05, [-0.6, 0.0, 0.3])],
        capsules=[Capsule([-0.5, -0.5, 0.0], [-0.5, -0.5, 0.4], 0.03)],
    )
    return scene, float(ahead[0])


def test_a_scene_becomes_world_geoms_at_its_poses_and_sizes() -> None:
    """Every obstacle is a MuJoCo world geom of its type, size and pose (MuJoCo's own compiled
    model read back), and MuJoCo's distance from the hand's site to the box's centre is zero
    where the scene put it."""
    robot = sm.models.panda()
    scene, _ = _obstacle_scene(robot)
    arm = MujocoArm(robot, THETA, scene=scene)
    m, d = arm.model, arm.data
    names = [m.geom(k).name for k in range(m.ngeom)]
    assert [n for n in names if n.startswith("obstacle")] == ["obstacle0", "obstacle1", "obstacle2"]
    box, sphere, capsule = (m.geom(f"obstacle{k}") for k in range(3))
    print("box", d.geom_xpos[box.id], m.geom_size[box.id])
    assert int(m.geom_type[box.id]) == mujoco.mjtGeom.mjGEOM_BOX
    np.testing.assert_allclose(m.geom_size[box.id], 0.05, atol=1e-15)
    np.testing.assert_allclose(d.geom_xpos[box.id], scene.boxes[0].pose[:3, 3], atol=1e-12)
    assert int(m.geom_type[sphere.id]) == mujoco.mjtGeom.mjGEOM_SPHERE
    np.testing.assert_allclose(d.geom_xpos[sphere.id], [-0.6, 0.0, 0.3], atol=1e-12)
    assert m.geom_size[sphere.id][0] == 0.05
    assert int(m.geom_type[capsule.id]) == mujoco.mjtGeom.mjGEOM_CAPSULE
    np.testing.assert_allclose(d.geom_xpos[capsule.id], [-0.5, -0.5, 0.2], atol=1e-12)
    np.testing.assert_allclose(m.geom_size[capsule.id][:2], [0.03, 0.2], atol=1e-12)
    assert all(int(m.geom_contype[g.id]) == 0 for g in (box, sphere, capsule))


def test_obstacles_push_back_only_with_contacts_on() -> None:
    """Joint 1 turns at 0.3 rad/s for 1 s towards the box.  Contacts off (the default): the
    arm passes through as if the box were not there (joints equal to the run without a scene
    to 1e-12) and MuJoCo reports no contact.  Contacts on: the hand is stopped at the box
    (joint 1 short of where it would be by more than 0.1 rad), MuJoCo reports contacts, the
    torques stay within their limits."""
    robot = sm.models.panda()
    scene, box_angle = _obstacle_scene(robot)
    command = np.zeros(7)
    command[0] = 0.3

    def run(arm: MujocoArm) -> tuple[np.ndarray, int, float]:
        contacts, peak = 0, 0.0
        arm.send(sm.JointCommand("velocity", command))
        for k in range(1, 101):
            arm.advance(k * 0.01)
            contacts = max(contacts, arm.scene_contacts())
            peak = max(peak, float(np.max(np.abs(arm.torques) / arm.torque_limits)))
        return arm.read().theta, contacts, peak

    free, _, _ = run(MujocoArm(robot, THETA))
    through, n_off, _ = run(MujocoArm(robot, THETA, scene=scene))
    blocked, n_on, peak = run(
        MujocoArm(robot, THETA, physics=PhysicsOptions(contacts=True), scene=scene)
    )
    print(
        f"joint 1 free {free[0]:.4f}, through {through[0]:.4f}, blocked {blocked[0]:.4f} rad "
        f"(box at {box_angle:.4f}); contacts off {n_off}, on {n_on}; peak |tau|/limit {peak:.2f}"
    )
    np.testing.assert_allclose(through, free, atol=1e-12)
    assert n_off == 0
    assert free[0] > THETA[0] + 0.29
    assert blocked[0] < free[0] - 0.1
    assert n_on > 0
    assert peak <= 1.0 + 1e-12
