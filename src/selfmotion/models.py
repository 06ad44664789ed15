"""Built-in robot models, each with the source of its numbers.

Lengths in metres, angles in radians, speeds in rad/s (or m/s for prismatic joints).
"""

from __future__ import annotations

import numpy as np

from .kinematics import Chain, TaskSpace, rot_x, translation

__all__ = [
    "gen3",
    "iiwa14",
    "panda",
    "planar3r",
    "prismatic_revolute",
    "rrc_k1207",
    "rrc_k1607",
    "ur5",
]

_INCH = 0.0254
_HALF_PI = np.pi / 2


#: The K-1207's joint acceleration limit [rad/s²], an estimate from the paper's Fig. 13
#: (:func:`rrc_k1207`).
K1207_ACCELERATION = 1.8
#: Franka's published joint acceleration limits of the Panda [rad/s²] (:func:`panda`).
PANDA_ACCELERATION = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)
#: The iiwa 14's joint acceleration limit [rad/s²], an estimate (:func:`iiwa14`).
IIWA_ACCELERATION = 10.0
#: The Gen3's joint acceleration limit [rad/s²], an estimate (:func:`gen3`).
GEN3_ACCELERATION = 5.0


def rrc_k1207(base: np.ndarray | None = None) -> Chain:
    """Robotics Research K-1207: the arm of the paper's experiments (Sec. 3, Fig. 3).

    Geometry: product of exponentials at the zero pose (arm straight along +x), from the public
    IK-Geo setup for the "RRC K-1207i" (``../shared/robots/rrc-k1207.md``); joint axes alternate
    roll (x) and pitch (z); A_i = Trans(p_{i−1,i}) Rot(h_i, θ_i) (Eq. 54), tool 7 in along x.

    Limits: joint 1's speed limit 1.2 rad/s is the paper's (Sec. 3, Fig. 13); the other joints'
    are not published and are *assumed* equal to it.  Position limits are not published either:
    ±π is assumed for the roll joints 1, 3, 5, 7 and ±3.0 rad (about ±172°) for the pitch joints
    2, 4, 6; override them with :meth:`Chain.with_limits`.  Accelerations are not published:
    :data:`K1207_ACCELERATION` (1.8 rad/s²) is an *estimate* from the paper's Fig. 13, where
    joint 1's target reaches its 1.2 rad/s limit 0.67 s after the goal of 2.05 s (at 2.72 s,
    Sec. 3), i.e. 1.2 / 0.67 rad/s²; it is assumed for every joint.

    ``base`` is an optional constant base transform (e.g. to mount the arm upright); the paper's
    x vector is expressed in whatever base frame this leaves.
    """
    ex, ey, ez = np.eye(3)
    axes = [ex, ez, ex, ez, ex, ez, ex]
    offsets_in = [
        0 * ex,
        20 * ex - 4 * ey,
        4 * ey,
        21.5 * ex + 3.375 * ey,
        -3.375 * ey,
        21.5 * ex + 3.325 * ey,
        -3.325 * ey,
    ]
    pitch = 3.0
    limits = [[-np.pi, np.pi] if i % 2 == 0 else [-pitch, pitch] for i in range(7)]
    return Chain.from_poe(
        axes,
        [o * _INCH for o in offsets_in],
        base=base,
        tool=translation(7 * _INCH * ex),
        position_limits=limits,
        speed_limits=np.full(7, 1.2),
        acceleration_limits=np.full(7, K1207_ACCELERATION),
        name="rrc_k1207",
    )


def planar3r(lengths: tuple[float, float, float] = (0.5, 0.4, 0.3)) -> Chain:
    """A planar 3R arm in the base x–y plane, axes along z; task (w_z, v_x, v_y), m = 3.

    An illustrative model, not a product: link lengths default to 0.5, 0.4, 0.3 m, position
    limits ±π and speed limits 1.0 rad/s are chosen, not published.  With m = 3 and n = 3 it is
    not redundant; use it for 2D task-space checks (and ``planar3r`` with a point task for k = 1).
    """
    ex, ez = np.eye(3)[0], np.eye(3)[2]
    l1, l2, l3 = lengths
    return Chain.from_poe(
        [ez, ez, ez],
        [0 * ex, l1 * ex, l2 * ex],
        tool=translation(l3 * ex),
        position_limits=[[-np.pi, np.pi]] * 3,
        speed_limits=np.full(3, 1.0),
        task=TaskSpace("planar"),
        name="planar3r",
    )


def prismatic_revolute() -> Chain:
    """The paper's 2-joint example (Sec. 2.1): x = θ₁ + 0.5 cos θ₂, J = [1, −0.5 sin θ₂].

    Joint 1 slides along the base x axis, joint 2 turns about z and carries a 0.5 m link; the
    task is the x coordinate of the tip point (a point task, m = 1, so k = 1).  Limits are
    illustrative: θ₁ ∈ [−2, 2] m, θ₂ ∈ [−π, π], speeds 1 m/s and 1 rad/s.
    """
    ex, ez = np.eye(3)[0], np.eye(3)[2]
    return Chain.from_poe(
        [ex, ez],
        [0 * ex, 0 * ex],
        joint_kinds=["prismatic", "revolute"],
        tool=translation(0.5 * ex),
        position_limits=[[-2.0, 2.0], [-np.pi, np.pi]],
        speed_limits=np.array([1.0, 1.0]),
        task=TaskSpace("point", (0,)),
        name="prismatic_revolute",
    )


def rrc_k1607() -> Chain:
    """Robotics Research K-1607: a sibling of the K-1207 with an independently sourced geometry.

    Geometry: modified (Craig) DH from Stephen Leake's public Ada library SAL, package body
    ``SAL.Math_Float_RRC_K1607_Nominal`` (function ``Geometry``; its ``Den_Hart.To_Pose`` is
    Rot_x(α_{i−1}) Trans_x(a_{i−1}) Rot_z(θ_i) Trans_z(d_i)).  In inches: a₂ = −5.625, d₃ = 27,
    a₃ = −4.25, a₄ = 4.25, d₅ = 27, a₅ = −3.125, a₆ = 3.125, all other a, d zero; twists
    α₀..α₆ = 0, +90°, −90°, +90°, −90°, +90°, −90°; no θ offsets.  Tool (``Tlast_T_Tp``): 6.6 in
    + 0.005 m along the last z (SAL: "new G10 toolplate thicker than original aluminum").
    The base frame is at the intersection of joints 1 and 2; at θ = 0 the arm points straight
    along +z (SAL: "all joints are at zero when the arm is straight out").  SAL flags as near
    singular |θ₃ ∓ π/2| < 0.12, |θ₄| < 0.6 and |θ₆| < 0.02.

    Limits: not published in SAL.  Speeds are *assumed* 1.2 rad/s for every joint (the K-1207's
    joint-1 value, paper Sec. 3); positions are *assumed* ±π for the roll joints 1, 3, 5, 7 and
    ±3.0 rad for the pitch joints 2, 4, 6, as for :func:`rrc_k1207`.  Override them with
    :meth:`Chain.with_limits`.
    """
    inch = [
        (0.0, 0.0, 0.0),
        (0.0, _HALF_PI, 0.0),
        (-5.625, -_HALF_PI, 27.0),
        (-4.25, _HALF_PI, 0.0),
        (4.25, -_HALF_PI, 27.0),
        (-3.125, _HALF_PI, 0.0),
        (3.125, -_HALF_PI, 0.0),
    ]
    rows = [(a * _INCH, alpha, d * _INCH, 0.0) for a, alpha, d in inch]
    pitch = 3.0
    limits = [[-np.pi, np.pi] if i % 2 == 0 else [-pitch, pitch] for i in range(7)]
    return Chain.from_dh(
        rows,
        "modified",
        tool=translation([0.0, 0.0, 6.6 * _INCH + 0.005]),
        position_limits=limits,
        speed_limits=np.full(7, 1.2),
        name="rrc_k1607",
    )


def panda() -> Chain:
    """Franka Emika Panda (FER), 7 joints, up to the flange frame ``panda_link8``.

    Geometry: the modified (Craig) DH table of the Franka FCI documentation ("Robot and
    interface specifications → Denavit–Hartenberg parameters",
    https://frankaemika.github.io/docs/control_parameters.html), rows (a_{i−1}, α_{i−1}, d_i):
    (0, 0, 0.333), (0, −π/2, 0), (0, π/2, 0.316), (0.0825, π/2, 0), (−0.0825, −π/2, 0.384),
    (0, π/2, 0), (0.088, π/2, 0), no θ offsets; flange d = 0.107 along the last z.  It equals
    the ``panda_arm.xacro`` joint origins of franka_description (``tests/test_urdf.py``).
    At θ = 0 the flange is at (0.088, 0, 0.926) — but θ = 0 is outside joint 4's range.

    Limits: the same page, "Limits for Panda": positions [rad] ±2.8973, ±1.7628, ±2.8973,
    [−3.0718, −0.0698], ±2.8973, [−0.0175, 3.7525], ±2.8973; speeds 2.1750 rad/s for joints 1–4
    and 2.6100 rad/s for joints 5–7 (also the URDF ``<limit>`` values); accelerations
    15, 7.5, 10, 12.5, 15, 20, 20 rad/s² (:data:`PANDA_ACCELERATION`; libfranka's
    ``kMaxJointAcceleration``).  Not the FR3's limits.
    """
    rows = [
        (0.0, 0.0, 0.333, 0.0),
        (0.0, -_HALF_PI, 0.0, 0.0),
        (0.0, _HALF_PI, 0.316, 0.0),
        (0.0825, _HALF_PI, 0.0, 0.0),
        (-0.0825, -_HALF_PI, 0.384, 0.0),
        (0.0, _HALF_PI, 0.0, 0.0),
        (0.088, _HALF_PI, 0.0, 0.0),
    ]
    return Chain.from_dh(
        rows,
        "modified",
        tool=translation([0.0, 0.0, 0.107]),
        position_limits=[
            [-2.8973, 2.8973],
            [-1.7628, 1.7628],
            [-2.8973, 2.8973],
            [-3.0718, -0.0698],
            [-2.8973, 2.8973],
            [-0.0175, 3.7525],
            [-2.8973, 2.8973],
        ],
        speed_limits=[2.1750] * 4 + [2.6100] * 3,
        acceleration_limits=PANDA_ACCELERATION,
        name="panda",
        joint_names=[f"panda_joint{i}" for i in range(1, 8)],
    )


def iiwa14() -> Chain:
    """KUKA LBR iiwa 14 R820, 7 joints, up to the media flange.

    Geometry: modified DH from the KUKA Sunrise Toolbox (Modi1987/KST-Kuka-Sunrise-Toolbox,
    ``constDhDataOf14R820.m``, citing KUKA's "Medien-Flansch" manual): a = 0,
    α_{i−1} = 0, −π/2, π/2, π/2, −π/2, −π/2, π/2, d = 0.36, 0, 0.42, 0, 0.40, 0, 0.126 m (d₇
    includes the 0.045 m flange), no offsets.  It equals the Drake URDF
    ``iiwa14_no_collision.urdf`` to ``iiwa_link_7`` plus 0.045 m in z (``tests/test_models.py``).

    Limits: KUKA LBR iiwa brochure (p. 30, quoted in Drake's ``iiwa_description/README.md``):
    positions ±170°, ±120°, ±170°, ±120°, ±170°, ±120°, ±175°; speeds 85, 85, 100, 75, 130,
    135, 135 °/s (the 14 R820's; 98/98/100/130/140/180/180 °/s are the 7 R800's).
    """
    alphas = [0.0, -_HALF_PI, _HALF_PI, _HALF_PI, -_HALF_PI, -_HALF_PI, _HALF_PI]
    ds = [0.36, 0.0, 0.42, 0.0, 0.40, 0.0, 0.126]
    range_deg = np.array([170, 120, 170, 120, 170, 120, 175], dtype=float)
    speed_deg = np.array([85, 85, 100, 75, 130, 135, 135], dtype=float)
    return Chain.from_dh(
        [(0.0, alpha, d, 0.0) for alpha, d in zip(alphas, ds, strict=True)],
        "modified",
        position_limits=np.deg2rad(np.stack([-range_deg, range_deg], axis=1)),
        speed_limits=np.deg2rad(speed_deg),
        acceleration_limits=np.full(7, IIWA_ACCELERATION),
        name="iiwa14",
    )


def gen3() -> Chain:
    """Kinova Gen3, 7 joints, spherical wrist, no gripper, up to the interface module.

    Geometry: the classic (standard) DH table of the Kinova Gen3 User Guide ("Classic DH
    parameters – 7 DoF spherical wrist", transcribed in mattking-smith/Denavit-Hartenberg-
    Kinematics ``scripts/KinovaGen3_DH.m``): a fixed base row Rot_x(π), then a = 0, α = π/2
    for joints 1–6 and π for joint 7, d = −0.2848, −0.0118, −0.4208, −0.0128, −0.3143, 0,
    −0.1674 m, θ offsets 0, π, π, π, π, π, π.  The guide's lengths are rounded to 0.1 mm, so
    this differs from the kortex URDF (``gen3_macro.xacro``) by up to about 0.5 mm in position
    (orientation agrees); ``tests/test_models.py`` checks that.

    Limits: Kinovarobotics/ros_kortex ``kortex_description/arms/gen3/7dof/urdf/gen3_macro.xacro``:
    joints 1, 3, 5, 7 continuous (no position limit), joints 2, 4, 6 ±2.41, ±2.66, ±2.23 rad;
    speeds 1.3963 rad/s (80 °/s) for joints 1–4 and 1.2218 rad/s (70 °/s) for joints 5–7.
    Accelerations are not in that file: :data:`GEN3_ACCELERATION` (5 rad/s² per joint) is an
    *estimate* for its lighter, slower actuators (half the iiwa's estimate).
    """
    pi = np.pi
    alphas = [_HALF_PI] * 6 + [pi]
    ds = [-0.2848, -0.0118, -0.4208, -0.0128, -0.3143, 0.0, -0.1674]
    offsets = [0.0] + [pi] * 6
    inf = np.inf
    return Chain.from_dh(
        [(0.0, alpha, d, o) for alpha, d, o in zip(alphas, ds, offsets, strict=True)],
        "standard",
        base=rot_x(pi),
        position_limits=[
            [-inf, inf],
            [-2.41, 2.41],
            [-inf, inf],
            [-2.66, 2.66],
            [-inf, inf],
            [-2.23, 2.23],
            [-inf, inf],
        ],
        speed_limits=[1.3963] * 4 + [1.2218] * 3,
        acceleration_limits=np.full(7, GEN3_ACCELERATION),
        name="gen3",
    )


def ur5() -> Chain:
    """Universal Robots UR5 (CB3, "serie 3"), 6 joints, up to the tool flange; not redundant.

    Geometry: UR's standard DH table for the UR5 (universal-robots.com, "DH parameters for
    calculations of kinematics and dynamics"; the same numbers in ros-industrial/universal_robot
    ``ur_description/config/ur5/physical_parameters.yaml``): d₁ = 0.089159, a₂ = −0.425,
    a₃ = −0.39225, d₄ = 0.10915, d₅ = 0.09465, d₆ = 0.0823 m, α = π/2, 0, 0, π/2, −π/2, 0, no
    offsets.  At θ = 0 the flange is at (−0.81725, −0.19145, −0.005491).

    Limits: ``ur_description/config/ur5/joint_limits.yaml`` (citing the UR5/CB3 User Manual):
    ±2π for every joint except the elbow (joint 3), which it limits to ±π because the shoulder
    blocks it; speeds 180 °/s = π rad/s for every joint.
    """
    rows = [
        (0.0, _HALF_PI, 0.089159, 0.0),
        (-0.425, 0.0, 0.0, 0.0),
        (-0.39225, 0.0, 0.0, 0.0),
        (0.0, _HALF_PI, 0.10915, 0.0),
        (0.0, -_HALF_PI, 0.09465, 0.0),
        (0.0, 0.0, 0.0823, 0.0),
    ]
    two_pi = 2 * np.pi
    limits = [[-two_pi, two_pi]] * 6
    limits[2] = [-np.pi, np.pi]
    return Chain.from_dh(
        rows,
        "standard",
        position_limits=limits,
        speed_limits=np.full(6, np.pi),
        name="ur5",
    )
