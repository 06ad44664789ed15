"""A physics arm behind the host interface of :class:`~selfmotion.arm.SimulatedArm`: MuJoCo.

:class:`MujocoArm` has the simulated arm's interface — :meth:`~MujocoArm.send` a
:class:`~selfmotion.JointCommand`, :meth:`~MujocoArm.advance` time, :meth:`~MujocoArm.read` the
joints — and its host structure: a host loop at ``ArmOptions.host_rate_hz`` (28 Hz, the
paper's 36 ms loop, Sec. 3) latches the latest command; the joint servos run at every physics
step, ``ArmOptions.servo_rate_hz`` (≥ 500 Hz).  What differs is the plant: rigid-body dynamics
with gravity, joint damping and rotor armature, driven by joint torques within stated limits.

**The model** (:func:`build_mjcf`).  One MuJoCo body per joint, nested as the chain's A matrices
(Eq. 54): body i sits at L_i · M_i(offset_i) in its parent and carries a hinge (revolute) or
slide (prismatic) joint about a_i, so MuJoCo's qpos is θ and body i's world pose is U_i(θ)
(Eqs. 56–57); a site at the tool marks the hand.  Each body's mass properties
(:func:`body_inertias`):

* **URDF inertias** where the chain came from a URDF (``PhysicsOptions.urdf_inertias``, on by
  default): body i carries every kept URDF link that rides on U_i (the child link of joint i
  and the links fixed, or locked, to it), each link's ``<inertial>`` (mass m_k, centre c_k,
  tensor I_k about c_k, all in the link frame F_k) moved into the body frame and summed:
  m = Σ m_k, c = Σ m_k (F_k c_k) / m, I = Σ [R_k I_k R_kᵀ + m_k (‖d_k‖² E − d_k d_kᵀ)] with
  d_k = F_k c_k − c (parallel axes).  Links left out of the chain (behind joints neither on the
  path nor locked, e.g. unlocked fingers) carry no mass here; the base's links do not move.
* **Capsule estimates** otherwise (chains from DH / POE tables, or a body whose links have no
  ``<inertial>`` with mass > 0): a capsule along the segment to the next joint origin (to the
  tool for the last link), radius ``link_radius_m``, mass ``link_density_kg_m`` × length (at
  least ``min_link_mass_kg``), through MuJoCo's inertia from geoms — documented estimates, not
  the vendors' data.

Either way the capsules are drawn (massless when URDF inertias are used).  Contacts are off
(the arm alone) by default.

**Obstacles.**  A :class:`~selfmotion.collision.Scene` given to :class:`MujocoArm` (or
:func:`build_mjcf`) becomes fixed world geoms — boxes, spheres, capsules at their poses — for
the view and for collision checks (``data.contact`` / :meth:`MujocoArm.scene_contacts`).  With
``PhysicsOptions.contacts`` they also push back: contacts between the arm's link geoms and the
obstacles only (``contype``/``conaffinity`` keep the arm's own links from touching each other;
adjacent links would always touch), with MuJoCo's default soft contact.

**The servos** behave like an industrial host interface's joint loops.  From the latched
command a target velocity θ̇* is formed exactly as in :class:`~selfmotion.arm.SimulatedArm`
(velocity command; position command → clip(k_p (θ_cmd − θ), ±θ̇_max); stop → 0; saturated at
the speed limits and counted), and the joint torque is

    τ = c(θ, θ̇) + D θ̇* + M(θ) (θ̇* − θ̇) / τ_v

— gravity and Coriolis compensation c (MuJoCo's ``qfrc_bias``), the joints' viscous friction D
fed forward (as controllers with identified friction do), and a velocity loop with the time
constant τ_v = ``velocity_time_constant_s`` through the joint-space inertia M (so an
unsaturated joint follows θ̇* with the kinematic arm's first-order response).  τ is limited to
the stated torque limits (:func:`torque_limits`); every physics step in which a joint's torque
had to be limited is counted in ``torque_saturations`` — nothing is clipped silently.

**Host loop.**  Latching, command validity (a time-stamped command expires, and the arm stops
by itself), :meth:`~selfmotion.arm.HostInterface.halt` and the counters are the simulated
arm's own (:class:`~selfmotion.arm.HostInterface`).

**Limits.**  A position command beyond a position limit raises :class:`JointLimitError` when
it is sent, as on the simulated arm; the model's joint ranges are enforced by MuJoCo's limit
constraint and ``limit_stops`` counts the physics steps in which a joint was at or past one.
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass
from types import ModuleType
from typing import Any
from xml.sax.saxutils import quoteattr

import numpy as np

from ._validate import FloatArray, as_finite_array, check_number
from .arm import ArmOptions, ArmReading, HostInterface
from .collision import Scene
from .errors import InvalidInputError, ModelError, SelfMotionError
from .kinematics import Chain

#: The pip extra that installs MuJoCo.
EXTRA = "mujoco"

#: Published peak joint torques [N·m] of the built-in models, by chain name.  Sources:
#: Franka Emika Panda datasheet (FCI "robot and interface specifications": 87 N·m joints 1–4,
#: 12 N·m joints 5–7); KUKA LBR iiwa 14 R820 specification (320, 320, 176, 176, 110, 40,
#: 40 N·m); Kinova Gen3 7-DoF user guide (large actuators 39 N·m, small 9 N·m).  Chains not
#: listed get :func:`torque_limits`' estimate.
PUBLISHED_TORQUE_LIMITS_NM: dict[str, tuple[float, ...]] = {
    "panda": (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0),
    "iiwa14": (320.0, 320.0, 176.0, 176.0, 110.0, 40.0, 40.0),
    "gen3": (39.0, 39.0, 39.0, 39.0, 9.0, 9.0, 9.0),
}


class MujocoUnavailableError(SelfMotionError, ImportError):
    """MuJoCo, which :class:`MujocoArm` needs, is not installed (the ``mujoco`` extra)."""


def _mujoco() -> ModuleType:
    try:
        return importlib.import_module("mujoco")
    except ImportError as exc:
        raise MujocoUnavailableError(
            f"MujocoArm needs MuJoCo, which is not installed: pip install 'selfmotion[{EXTRA}]'"
        ) from exc


@dataclass(frozen=True)
class PhysicsOptions:
    """The physical parameters of :class:`MujocoArm`'s model (units in the names; module
    docstring for how each is used; every default is a documented estimate).

    link_radius_m: capsule radius of every link (0.045 m, a mid-size arm's link).
    link_density_kg_m: mass per metre of link (8 kg/m: a 1 m-reach 7-joint arm of ~8–15 kg).
    min_link_mass_kg: the least mass of a link, also the mass of a link of zero length (0.6 kg).
    damping_nms_rad: viscous joint damping (0.5 N·m·s/rad or N·s/m).
    armature_kgm2: reflected rotor inertia added to each joint (0.05 kg·m², a harmonic drive's
        order of magnitude).
    gravity_m_s2: the gravity vector in the base frame ((0, 0, −9.81)).
    torque_limits_nm: per-joint torque limits [N·m or N]; None takes :func:`torque_limits`.
    urdf_inertias: use the URDF ``<inertial>`` data a chain from a URDF keeps (True); False
        takes the capsule estimates for every body.
    contacts: the scene's obstacles push back on the arm's links (True); False (the default)
        leaves contacts off: obstacles are drawn and can be checked, the arm passes through.
    """

    link_radius_m: float = 0.045
    link_density_kg_m: float = 8.0
    min_link_mass_kg: float = 0.6
    damping_nms_rad: float = 0.5
    armature_kgm2: float = 0.05
    gravity_m_s2: tuple[float, float, float] = (0.0, 0.0, -9.81)
    torque_limits_nm: tuple[float, ...] | None = None
    urdf_inertias: bool = True
    contacts: bool = False

    def __post_init__(self) -> None:
        for flag in ("urdf_inertias", "contacts"):
            if not isinstance(getattr(self, flag), bool):
                raise InvalidInputError(
                    f"{flag} must be True or False, got {getattr(self, flag)!r}"
                )
        for name in ("link_radius_m", "link_density_kg_m", "min_link_mass_kg"):
            check_number(getattr(self, name), name, low=0.0, low_open=True)
        for name in ("damping_nms_rad", "armature_kgm2"):
            check_number(getattr(self, name), name, low=0.0)
        g = as_finite_array(self.gravity_m_s2, "gravity_m_s2", (3,))
        object.__setattr__(self, "gravity_m_s2", (float(g[0]), float(g[1]), float(g[2])))
        if self.torque_limits_nm is not None:
            lim = as_finite_array(self.torque_limits_nm, "torque_limits_nm", (None,))
            if np.any(lim <= 0.0):
                raise InvalidInputError(f"torque_limits_nm must be > 0, got {lim}")
            object.__setattr__(self, "torque_limits_nm", tuple(float(v) for v in lim))


def _quat(R: FloatArray) -> FloatArray:
    """The unit quaternion (w, x, y, z) of a rotation matrix (MuJoCo's order)."""
    mujoco = _mujoco()
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=np.float64).ravel())
    return q


def _fmt(values: Any) -> str:
    return " ".join(repr(float(v)) for v in np.ravel(values))


def _body_frames(robot: Chain) -> list[FloatArray]:
    """Body i's pose in its parent: L_i · M_i(offset_i) (module docstring)."""
    frames = []
    for joint in robot.joints:
        M = np.eye(4)
        if joint.kind == "revolute":
            a = joint.axis
            K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
            c, s = math.cos(joint.offset), math.sin(joint.offset)
            M[:3, :3] = np.eye(3) + s * K + (1.0 - c) * (K @ K)
        else:
            M[:3, 3] = joint.axis * joint.offset
        frames.append(joint.origin @ M)
    return frames


@dataclass(frozen=True, eq=False)
class BodyInertia:
    """The mass properties of body i (frame U_i): ``mass`` [kg], ``com`` (3,) [m] and ``inertia``
    (3, 3) about the centre of mass [kg m²] in the body frame; ``source`` "urdf" (with the
    ``links`` summed) or "capsule" (the estimate, computed by MuJoCo from the geom: mass, com and
    inertia are then None's stand-ins, NaN)."""

    mass: float
    com: FloatArray
    inertia: FloatArray
    source: str
    links: tuple[str, ...] = ()


def body_inertias(robot: Chain, physics: PhysicsOptions | None = None) -> list[BodyInertia]:
    """Each body's mass properties and where they come from (module docstring)."""
    opts = physics or PhysicsOptions()
    out = []
    for i in range(robot.n):
        riding = [
            link
            for link in robot.links
            if link.joint_index == i and link.inertial is not None and link.inertial.mass > 0.0
        ]
        if not opts.urdf_inertias or not riding:
            nan = np.full(3, np.nan)
            out.append(BodyInertia(math.nan, nan, np.full((3, 3), np.nan), "capsule"))
            continue
        masses = np.array([link.inertial.mass for link in riding if link.inertial is not None])
        centres = np.array(
            [
                link.offset[:3, :3] @ link.inertial.com + link.offset[:3, 3]
                for link in riding
                if link.inertial is not None
            ]
        )
        mass = float(masses.sum())
        com = masses @ centres / mass
        inertia = np.zeros((3, 3))
        for link, m_k, c_k in zip(riding, masses, centres, strict=True):
            assert link.inertial is not None
            R = link.offset[:3, :3]
            d = c_k - com
            inertia += R @ link.inertial.inertia @ R.T + m_k * (d @ d * np.eye(3) - np.outer(d, d))
        out.append(BodyInertia(mass, com, inertia, "urdf", tuple(link.name for link in riding)))
    return out


def _scene_geoms(scene: Scene, contacts: bool) -> list[str]:
    """World geoms ``obstacle<k>`` for the scene's obstacles (boxes, spheres, capsules in
    that order, as :meth:`Scene.capsule_distances` numbers them); they only receive contacts
    (``conaffinity`` 1, ``contype`` 0) and only when ``contacts``."""
    flags = f'contype="0" conaffinity="{int(contacts)}"'
    colour = 'rgba="0.3 0.45 0.8 0.6"'
    out: list[str] = []
    for box in scene.boxes:
        out.append(
            f'    <geom name="obstacle{len(out)}" type="box" size="{_fmt(box.half)}" '
            f'pos="{_fmt(box.pose[:3, 3])}" quat="{_fmt(_quat(box.pose[:3, :3]))}" '
            f"{flags} {colour}/>"
        )
    for sphere in scene.spheres:
        out.append(
            f'    <geom name="obstacle{len(out)}" type="sphere" size="{sphere.radius!r}" '
            f'pos="{_fmt(sphere.center)}" {flags} {colour}/>'
        )
    for cap in scene.capsules:
        if float(np.linalg.norm(cap.p1 - cap.p0)) > 1e-9:
            shape = f'type="capsule" fromto="{_fmt(np.concatenate([cap.p0, cap.p1]))}"'
        else:  # a capsule of zero length is a sphere (MuJoCo refuses a zero-length fromto)
            shape = f'type="sphere" pos="{_fmt(cap.p0)}"'
        if cap.radius <= 0.0:
            raise InvalidInputError(
                f"obstacle{len(out)}: MuJoCo needs a capsule radius > 0 [m], got 0"
            )
        out.append(
            f'    <geom name="obstacle{len(out)}" {shape} size="{cap.radius!r}" {flags} {colour}/>'
        )
    return out


def build_mjcf(
    robot: Chain, physics: PhysicsOptions | None = None, scene: Scene | None = None
) -> str:
    """The MJCF text of ``robot``'s model (module docstring): nested bodies, one joint each,
    capsule links, URDF inertias or capsule estimates (:func:`body_inertias`), the hand site
    ``hand`` at the tool; the ``scene``'s obstacles as world geoms ``obstacle<k>``; contacts
    off unless ``physics.contacts`` (then arm–obstacle contacts only)."""
    opts = physics or PhysicsOptions()
    if scene is not None and not isinstance(scene, Scene):
        raise InvalidInputError(f"scene: expected a Scene, got {type(scene).__name__}")
    frames = _body_frames(robot)
    inertias = body_inertias(robot, opts)
    n = robot.n
    ends = [robot.joints[i + 1].origin[:3, 3] for i in range(n - 1)] + [robot.tool[:3, 3]]
    lines = [
        f"<mujoco model={quoteattr(robot.name)}>",
        '  <compiler angle="radian" inertiafromgeom="auto" autolimits="true"/>',
        f'  <option gravity="{_fmt(opts.gravity_m_s2)}">'
        + ("" if opts.contacts else '<flag contact="disable"/>')
        + "</option>",
        "  <worldbody>",
    ]
    if scene is not None:
        lines += _scene_geoms(scene, opts.contacts)
    link_flags = 'contype="1" conaffinity="0"'
    indent = "    "
    for i, (joint, frame) in enumerate(zip(robot.joints, frames, strict=True)):
        lines.append(
            f'{indent}<body name="link{i + 1}" pos="{_fmt(frame[:3, 3])}" '
            f'quat="{_fmt(_quat(frame[:3, :3]))}">'
        )
        kind = "hinge" if joint.kind == "revolute" else "slide"
        limited = bool(np.isfinite(joint.lower) and np.isfinite(joint.upper))
        rng = f' range="{_fmt([joint.lower, joint.upper])}"' if limited else ""
        lines.append(
            f'{indent}  <joint name={quoteattr(joint.name)} type="{kind}" '
            f'axis="{_fmt(joint.axis)}" damping="{opts.damping_nms_rad!r}" '
            f'armature="{opts.armature_kgm2!r}" limited="{str(limited).lower()}"{rng}/>'
        )
        end = ends[i]
        length = float(np.linalg.norm(end))
        mass = max(opts.min_link_mass_kg, opts.link_density_kg_m * length)
        body = inertias[i]
        if body.source == "urdf":
            I = body.inertia
            full = [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]
            lines.append(
                f'{indent}  <inertial pos="{_fmt(body.com)}" mass="{body.mass!r}" '
                f'fullinertia="{_fmt(full)}"/>'
            )
            mass = 0.0
        if length > 1e-3:
            lines.append(
                f'{indent}  <geom type="capsule" fromto="0 0 0 {_fmt(end)}" '
                f'size="{opts.link_radius_m!r}" mass="{mass!r}" {link_flags}/>'
            )
        else:
            lines.append(
                f'{indent}  <geom type="sphere" size="{opts.link_radius_m!r}" mass="{mass!r}" '
                f"{link_flags}/>"
            )
        if i == n - 1:
            lines.append(
                f'{indent}  <site name="hand" pos="{_fmt(robot.tool[:3, 3])}" '
                f'quat="{_fmt(_quat(robot.tool[:3, :3]))}"/>'
            )
        indent += "  "
    for _ in range(n):
        indent = indent[:-2]
        lines.append(f"{indent}</body>")
    lines += ["  </worldbody>", "</mujoco>"]
    return "\n".join(lines)


def torque_limits(robot: Chain, physics: PhysicsOptions | None = None) -> FloatArray:
    """Per-joint torque limits [N·m or N]: ``physics.torque_limits_nm`` if given, else the
    published ones (:data:`PUBLISHED_TORQUE_LIMITS_NM`), else an estimate: 2.5 × the largest
    static gravity torque of the model over 256 seeded configurations within the limits, plus
    5 N·m — room for gravity and for accelerating at the speed limits."""
    opts = physics or PhysicsOptions()
    if opts.torque_limits_nm is not None:
        lim = np.asarray(opts.torque_limits_nm, dtype=np.float64)
        if lim.shape != (robot.n,):
            raise InvalidInputError(
                f"torque_limits_nm: expected {robot.n} values for {robot.name!r}, got {lim.size}"
            )
        return lim
    published = PUBLISHED_TORQUE_LIMITS_NM.get(robot.name)
    if published is not None and len(published) == robot.n:
        return np.asarray(published, dtype=np.float64)
    mujoco = _mujoco()
    model = mujoco.MjModel.from_xml_string(build_mjcf(robot, opts))
    data = mujoco.MjData(model)
    thetas = robot.random_configurations(256, np.random.default_rng(0), margin=0.0)
    worst = np.zeros(robot.n)
    for theta in thetas:
        data.qpos[:] = theta
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        worst = np.maximum(worst, np.abs(data.qfrc_bias))
    return 2.5 * worst + 5.0


class MujocoArm(HostInterface):
    """The MuJoCo arm behind :class:`~selfmotion.arm.HostInterface` (module docstring): the
    host loop, command validity, :meth:`halt` and the counters are the simulated arm's; the
    plant is rigid-body physics stepped at ``ArmOptions.servo_rate_hz``.

    Extra counter: ``torque_saturations`` (physics steps in which a torque limit bound).
    ``torques`` is the last joint torque applied [N·m or N].
    """

    def __init__(
        self,
        robot: Chain,
        theta0: Any,
        options: ArmOptions | None = None,
        physics: PhysicsOptions | None = None,
        scene: Scene | None = None,
    ) -> None:
        super().__init__(robot, theta0, options)
        mujoco = _mujoco()
        self.physics = physics or PhysicsOptions()
        self.scene = scene
        if not np.all(np.isfinite(self._speed)):
            raise ModelError(f"{robot.name!r}: MujocoArm needs a speed limit on every joint")
        self.torque_limits = torque_limits(robot, self.physics)
        mjcf = build_mjcf(robot, self.physics, scene)  # bad input raises here, not as ModelError
        try:
            self.model = mujoco.MjModel.from_xml_string(mjcf)
        except ValueError as exc:
            raise ModelError(f"{robot.name!r}: MuJoCo did not compile the model: {exc}") from exc
        self.model.opt.timestep = self._servo_period
        self.data = mujoco.MjData(self.model)
        self.data.qpos[:] = self._theta0
        mujoco.mj_forward(self.model, self.data)
        self._mujoco = mujoco
        self._M = np.zeros((robot.n, robot.n))
        self._legacy_full_m = hasattr(self.data, "qM")
        self.torques = np.zeros(robot.n)
        self.torque_saturations = 0

    def scene_contacts(self) -> int:
        """How many contacts between the arm's links and the scene's obstacles MuJoCo found at
        the current state (0 without a scene; with ``contacts`` off, always 0: use
        :func:`selfmotion.collision.RobotBody` distances to check clearance then)."""
        return int(self.data.ncon)

    def hand_pose(self) -> FloatArray:
        """The hand's pose in the base frame from MuJoCo's own kinematics (the ``hand`` site)."""
        T = np.eye(4)
        site = self.model.site("hand").id
        T[:3, :3] = self.data.site_xmat[site].reshape(3, 3)
        T[:3, 3] = self.data.site_xpos[site]
        return T

    def _servo(self, h: float) -> None:
        mj, model, data = self._mujoco, self.model, self.data
        # mj_step1 computes M(θ) and c(θ, θ̇) at the current state; mj_step2 integrates with
        # the torque applied in between (MuJoCo's split step for controllers).
        mj.mj_step1(model, data)
        target = self._target_velocity(np.array(data.qpos))
        if self._legacy_full_m:  # MuJoCo 3: mj_fullM(m, dst, qM); 4: mj_fullM(m, d, dst)
            mj.mj_fullM(model, self._M, data.qM)
        else:
            mj.mj_fullM(model, data, self._M)
        tau_v = self.options.velocity_time_constant_s
        tau = data.qfrc_bias + self.physics.damping_nms_rad * target
        tau = tau + self._M @ (target - data.qvel) / tau_v
        over = np.abs(tau) > self.torque_limits
        if over.any():
            self.torque_saturations += 1
            tau = np.clip(tau, -self.torque_limits, self.torque_limits)
        data.qfrc_applied[:] = tau
        self.torques = tau
        mj.mj_step2(model, data)
        if np.any(data.qpos >= self._upper) or np.any(data.qpos <= self._lower):
            self.limit_stops += 1

    def read(self) -> ArmReading:
        """Measured joints (with noise if configured), velocities and the joint torques of the
        last physics step at the current time."""
        theta = np.array(self.data.qpos)
        if self.options.noise_std_rad > 0:
            theta = theta + self._rng.normal(0.0, self.options.noise_std_rad, theta.shape)
        return ArmReading(self.time_s, theta, np.array(self.data.qvel), self.torques.copy())


__all__ = [
    "PUBLISHED_TORQUE_LIMITS_NM",
    "BodyInertia",
    "MujocoArm",
    "MujocoUnavailableError",
    "PhysicsOptions",
    "body_inertias",
    "build_mjcf",
    "torque_limits",
]
