"""Chains read from URDF: the Panda file against the built-in model, and the reader's errors."""

from __future__ import annotations

import signal
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import selfmotion as sm
from selfmotion.kinematics import MAX_JOINTS, rot_z, urdf
from selfmotion.lie import inverse_pose

BASE, TIP = "panda_link0", "panda_link8"


@pytest.fixture
def urdf_panda(panda_urdf: Path) -> sm.Chain:
    return sm.Chain.from_urdf(panda_urdf, BASE, TIP)


def _configs(chain: sm.Chain, count: int = 200, seed: int = 0) -> np.ndarray:
    return chain.random_configurations(count, np.random.default_rng(seed))


def test_panda_urdf_equals_the_built_in_panda(urdf_panda: sm.Chain) -> None:
    """panda_link0 → panda_link8 of the URDF has the FK and spatial J of models.panda() to 1e-10."""
    built_in = sm.models.panda()
    thetas = _configs(built_in)
    T, J = urdf_panda.fk_and_jacobian(thetas)
    np.testing.assert_allclose(T, built_in.fk(thetas), atol=1e-10, rtol=0)
    np.testing.assert_allclose(J, built_in.jacobian(thetas), atol=1e-10, rtol=0)


def test_panda_urdf_limits_and_names_are_read(urdf_panda: sm.Chain) -> None:
    """URDF <limit> lower/upper/velocity become the limits; fixed panda_joint8 is folded away."""
    built_in = sm.models.panda()
    assert urdf_panda.n == 7
    assert urdf_panda.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    np.testing.assert_array_equal(urdf_panda.position_limits, built_in.position_limits)
    np.testing.assert_array_equal(urdf_panda.speed_limits, built_in.speed_limits)


def test_fixed_joints_below_the_tip_become_the_tool(panda_urdf: Path) -> None:
    """Tip panda_hand = flange · Rz(−π/4) (the fixed panda_hand_joint), J unchanged."""
    flange = sm.Chain.from_urdf(panda_urdf, BASE, TIP)
    hand = sm.Chain.from_urdf(panda_urdf, BASE, "panda_hand")
    thetas = _configs(flange, 50)
    np.testing.assert_allclose(hand.fk(thetas), flange.fk(thetas) @ rot_z(-np.pi / 4), atol=1e-12)
    np.testing.assert_allclose(hand.jacobian(thetas), flange.jacobian(thetas), atol=1e-12)


def test_a_sub_chain_is_the_full_chain_seen_from_its_base(panda_urdf: Path) -> None:
    """Base panda_link2: T_sub(θ₃..θ₇) = U₂(θ)⁻¹ T(θ), U₂ the full chain's 2nd partial product."""
    full = sm.Chain.from_urdf(panda_urdf, BASE, TIP)
    sub = sm.Chain.from_urdf(panda_urdf, "panda_link2", TIP, task=sm.TaskSpace("point", (0, 1, 2)))
    assert sub.joint_names == tuple(f"panda_joint{i}" for i in range(3, 8))
    for theta in _configs(full, 50):
        U2 = full.partial_products(theta)[1]
        np.testing.assert_allclose(sub.fk(theta[2:]), inverse_pose(U2) @ full.fk(theta), atol=1e-12)


@pytest.mark.parametrize(
    ("base", "tip", "words"),
    [
        ("panda_link0", "no_such_link", "tip_link 'no_such_link' is not a link"),
        ("world", "panda_link8", "base_link 'world' is not a link"),
        ("panda_hand", "camera_mount", "'camera_mount' is not below 'panda_hand'"),
        ("panda_link8", "panda_link0", "not a serial chain"),
        ("panda_link8", "panda_hand", "no movable joint"),
    ],
)
def test_bad_links_raise_model_error_naming_them(
    panda_urdf: Path, base: str, tip: str, words: str
) -> None:
    """Unknown links, a tip not below the base (non-serial path), no joint between: ModelError."""
    with pytest.raises(sm.ModelError) as info:
        sm.Chain.from_urdf(panda_urdf, base, tip)
    assert words in str(info.value)


@pytest.mark.parametrize(
    ("theta", "words"),
    [
        (np.zeros(6), "expected shape (7,) or (N, 7)"),
        (np.zeros(8), "expected shape (7,) or (N, 7)"),
        (np.zeros((4, 6)), "expected shape (7,) or (N, 7)"),
        (np.array([0.1, np.nan, 0, -1, 0, 1, 0]), "NaN"),
    ],
)
def test_wrong_joint_count_or_nan_raises_invalid_input(
    urdf_panda: sm.Chain, theta: np.ndarray, words: str
) -> None:
    """A joint vector of the wrong length or with NaN raises InvalidInputError naming the 7."""
    with pytest.raises(sm.InvalidInputError) as info:
        urdf_panda.fk_and_jacobian(theta)
    assert words in str(info.value)


_JOINT = """<robot name="r"><link name="a"/><link name="b"/>
<joint name="j" type="{type}"><parent link="a"/><child link="b"/>{extra}</joint></robot>"""


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("<robot", "cannot read URDF"),
        ("<model/>", "expected <robot>"),
        (_JOINT.format(type="floating", extra=""), "type 'floating' is not supported"),
        (_JOINT.format(type="revolute", extra=""), "needs a <limit>"),
        (
            _JOINT.format(
                type="revolute", extra='<origin xyz="0 nan 0"/><limit lower="-1" upper="1"/>'
            ),
            "finite numbers",
        ),
        (
            _JOINT.format(type="revolute", extra='<axis xyz="0 0"/><limit lower="-1" upper="1"/>'),
            "axis",
        ),
        (_JOINT.format(type="revolute", extra='<limit lower="1" upper="-1"/>'), "lower < upper"),
    ],
)
def test_malformed_urdf_raises_model_error(tmp_path: Path, text: str, words: str) -> None:
    """Unreadable XML, wrong root, unsupported joint type, no limits, bad numbers: ModelError."""
    path = tmp_path / "bad.urdf"
    path.write_text(text)
    with pytest.raises(sm.ModelError) as info:
        sm.Chain.from_urdf(path, "a", "b", task=sm.TaskSpace("point", (0,)))
    assert words in str(info.value)


def test_missing_urdf_file_raises_model_error(tmp_path: Path) -> None:
    """A path that does not exist raises ModelError naming it."""
    with pytest.raises(sm.ModelError, match=r"nothing\.urdf"):
        sm.Chain.from_urdf(tmp_path / "nothing.urdf", BASE, TIP)


def test_a_limit_that_is_not_a_number_names_the_file_and_joint(
    panda_urdf: Path, tmp_path: Path
) -> None:
    """A <limit lower="-2.8973rad"> raises ModelError naming the joint and the attribute, not a
    bare ValueError."""
    text = panda_urdf.read_text().replace('lower="-2.8973"', 'lower="-2.8973rad"', 1)
    path = tmp_path / "bad_limit.urdf"
    path.write_text(text)
    with pytest.raises(sm.ModelError, match=r"panda_joint1.*limit lower"):
        sm.Chain.from_urdf(path, "panda_link0", "panda_link8")


# ----------------------------------------------------------------------------- text and options
def test_urdf_text_and_bytes_give_the_chain_of_the_file(panda_urdf: Path) -> None:
    """from_urdf on the file's text (str) and its bytes builds the chain the path builds."""
    from_path = sm.Chain.from_urdf(panda_urdf, BASE, TIP)
    thetas = _configs(from_path, 20)
    for source in (panda_urdf.read_text(), panda_urdf.read_bytes(), str(panda_urdf)):
        chain = sm.Chain.from_urdf(source, BASE, TIP)
        assert chain.joint_names == from_path.joint_names
        np.testing.assert_array_equal(chain.fk(thetas), from_path.fk(thetas))


def test_a_misspelt_option_raises_model_error_listing_the_options(panda_urdf: Path) -> None:
    """An unknown keyword (``taks=``) is refused, not ignored: ModelError naming the options."""
    with pytest.raises(sm.ModelError, match=r"unknown option.*'taks'.*allow_gripper_joints"):
        sm.Chain.from_urdf(panda_urdf, BASE, TIP, taks=None)  # type: ignore[call-arg]


def _with_fingers(panda_urdf: Path) -> str:
    """The Panda file with franka_ros' two finger joints under panda_hand (the second mimics)."""
    fingers = """
  <link name="panda_leftfinger"/>
  <link name="panda_rightfinger"/>
  <joint name="panda_finger_joint1" type="prismatic">
    <parent link="panda_hand"/><child link="panda_leftfinger"/>
    <origin xyz="0 0 0.0584" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit effort="20" lower="0.0" upper="0.04" velocity="0.2"/>
  </joint>
  <joint name="panda_finger_joint2" type="prismatic">
    <parent link="panda_hand"/><child link="panda_rightfinger"/>
    <origin xyz="0 0 0.0584" rpy="0 0 0"/><axis xyz="0 -1 0"/>
    <limit effort="20" lower="0.0" upper="0.04" velocity="0.2"/>
    <mimic joint="panda_finger_joint1"/>
  </joint>
</robot>"""
    return panda_urdf.read_text().replace("</robot>", fingers)


def test_a_path_through_a_gripper_finger_is_refused_suggesting_the_hand(panda_urdf: Path) -> None:
    """Tip panda_leftfinger: ModelError naming panda_finger_joint1 and suggesting
    tip_link='panda_hand' (a controller would otherwise move the finger as an arm joint)."""
    text = _with_fingers(panda_urdf)
    with pytest.raises(sm.ModelError) as info:
        sm.Chain.from_urdf(text, BASE, "panda_leftfinger")
    assert "['panda_finger_joint1']" in str(info.value)
    assert "tip_link='panda_hand'" in str(info.value)
    hand = sm.Chain.from_urdf(text, BASE, "panda_hand")
    assert hand.n == 7


def test_allow_gripper_joints_keeps_the_finger_as_a_prismatic_joint(panda_urdf: Path) -> None:
    """With allow_gripper_joints=True the finger is the chain's 8th (prismatic) joint."""
    chain = sm.Chain.from_urdf(
        _with_fingers(panda_urdf), BASE, "panda_leftfinger", allow_gripper_joints=True
    )
    assert chain.n == 8
    assert chain.joint_names[-1] == "panda_finger_joint1"
    assert not chain.is_revolute[-1]


# ----------------------------------------------------------------------------- hostile files
def _chain_text(joints: list[tuple[str, str, str]], links: list[str]) -> str:
    body = "".join(f'<link name="{name}"/>' for name in links)
    for name, parent, child in joints:
        body += (
            f'<joint name="{name}" type="revolute"><parent link="{parent}"/>'
            f'<child link="{child}"/><limit lower="-1" upper="1"/></joint>'
        )
    return f'<robot name="r">{body}</robot>'


class _HangError(Exception):
    pass


def _within(seconds: int, call: Any) -> Any:
    """``call()`` under SIGALRM: a call that would hang fails the test instead."""

    def expire(signum: int, frame: Any) -> None:
        raise _HangError(f"no answer within {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        return call()
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


@pytest.mark.parametrize(
    ("joints", "tip", "words"),
    [
        ([("j1", "a", "b"), ("j2", "b", "c"), ("j3", "c", "b")], "c", "link 'b' has two parent"),
        ([("j1", "b", "c"), ("j2", "c", "b")], "c", "['j1', 'j2'] form a loop"),
        ([("j1", "a", "b"), ("j2", "c", "d"), ("j3", "d", "c")], "b", "form a loop"),
        ([("j1", "a", "b"), ("j2", "b", "b")], "b", "'b' as both parent and child"),
    ],
)
def test_a_urdf_that_is_not_a_tree_is_refused_at_once(
    joints: list[tuple[str, str, str]], tip: str, words: str
) -> None:
    """A loop of joints (on the path or elsewhere) or a joint from a link to itself: ModelError
    naming it within 5 s (the walk used to run forever)."""
    text = _chain_text(joints, ["a", "b", "c", "d"])
    with pytest.raises(sm.ModelError) as info:
        _within(5, lambda: sm.Chain.from_urdf(text, "a", tip))
    assert words in str(info.value)


def test_a_urdf_of_a_hundred_thousand_joints_is_refused_within_seconds() -> None:
    """10⁵ joints (> MAX_JOINTS = 1000): ModelError stating the limit, well within 30 s."""
    count = 100_000
    links = [f"l{i}" for i in range(count + 1)]
    joints = [(f"j{i}", f"l{i}", f"l{i + 1}") for i in range(count)]
    text = _chain_text(joints, links)
    with pytest.raises(sm.ModelError, match=r"100000 <joint> elements; at most 1000"):
        _within(30, lambda: sm.Chain.from_urdf(text, "l0", f"l{count}"))


def test_a_thousand_joint_urdf_is_read() -> None:
    """MAX_JOINTS joints in a line are accepted (the limit is inclusive)."""
    count = MAX_JOINTS
    joints = [(f"j{i}", f"l{i}", f"l{i + 1}") for i in range(count)]
    chain = sm.Chain.from_urdf(
        _chain_text(joints, [f"l{i}" for i in range(count + 1)]), "l0", f"l{count}"
    )
    assert chain.n == count


def test_a_file_larger_than_the_limit_is_refused_before_parsing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A file (or text) over MAX_URDF_BYTES: ModelError stating the size and the limit."""
    monkeypatch.setattr(urdf, "MAX_URDF_BYTES", 100)
    text = _chain_text([("j", "a", "b")], ["a", "b"]) + " " * 100
    path = tmp_path / "big.urdf"
    path.write_text(text)
    for source in (path, text):
        with pytest.raises(sm.ModelError, match=r"more than 100 accepted"):
            sm.Chain.from_urdf(source, "a", "b")


def test_an_axis_of_huge_entries_is_normalised_not_zeroed() -> None:
    """axis "1e308 1e308 0": |a| overflows, yet the unit axis is (1, 1, 0)/√2 (scaled first);
    "0 0 0" stays refused."""
    text = _JOINT.format(
        type="revolute", extra='<axis xyz="1e308 1e308 0"/><limit lower="-1" upper="1"/>'
    )
    chain = sm.Chain.from_urdf(text, "a", "b", task=sm.TaskSpace("point", (0,)))
    np.testing.assert_allclose(chain.joints[0].axis, [2**-0.5, 2**-0.5, 0.0], rtol=1e-15)
    zero = _JOINT.format(type="revolute", extra='<axis xyz="0 0 0"/><limit lower="-1" upper="1"/>')
    with pytest.raises(sm.ModelError, match="axis"):
        sm.Chain.from_urdf(zero, "a", "b", task=sm.TaskSpace("point", (0,)))
