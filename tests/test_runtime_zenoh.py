"""The multi-process system over zenoh (issue 13 §2; selfmotion.runtime.zenoh_transport).

Loopback only: every session listens and connects on 127.0.0.1 at ports the OS reports free,
multicast scouting off.  The record rules are checked on one session without processes (fast);
the system tests start the five module processes for real:

* peer mode (no router): the two-goal run reaches its goals; a module started by hand as a
  separate process (``selfmotion module arm --connect``) takes the arm's place;
* through a router started by the test (``zenohd`` if installed, else a zenoh session in
  ``router`` mode in its own process; every module a client of it): the two-goal run;
* killing the controller makes the relay's watchdog stop the arm within 3 relay periods;
* a late, a skipping and a foreign-layout message injected on the controller's command key are
  counted in the relay's state (late, dropped, refused).

Nothing asserts a rate or a duration: bounds on time are in the modules' own periods, widened
by the jitter they report.  Each run takes 10–15 s on the 2-core machine: they are marked
slow (``--run-slow``, as CI runs).
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("zenoh", reason="the zenoh transport needs the 'zenoh' extra")

from selfmotion.control.codes import ModeCode, StatusCode
from selfmotion.errors import OptionsError, RuntimeSystemError
from selfmotion.experiment_file import ExperimentSpec, load_experiment
from selfmotion.recording import Samples
from selfmotion.runtime import (
    EXIT_MODULE_FAILED,
    LAYOUT_VERSION,
    LayoutMismatchError,
    RunOutcome,
    RuntimeOptions,
    StartedSystem,
    run_processes,
)
from selfmotion.runtime.layout import JOINTS, RecordLayout, command_dtype, system_layouts
from selfmotion.runtime.records import record_key
from selfmotion.runtime.zenoh_transport import (
    MESSAGE_HEADER,
    ZenohRecord,
    free_locator,
    import_zenoh,
    open_session,
)

THETA0 = "[0.0, 0.5, 0.0, 1.2, 0.0, -0.7854, 0.3]"

TWO_GOALS = f"""
name = "zenoh_two_goals"
robot = "rrc_k1207"
theta0 = {THETA0}
duration_s = 6.0
[rates]
controller_hz = 60.0
record_hz = 20.0
[[goals]]
t = 0.0
dx = [0.0, 0.0, 0.0, 0.03, 0.0, 0.0]
p = [0.4]
[[goals]]
t = 3.0
dx = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
p = [0.0]
"""

LONG_SWING = f"""
name = "zenoh_long_swing"
robot = "rrc_k1207"
theta0 = {THETA0}
duration_s = 3.0
[[goals]]
t = 0.0
dx = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
p = [1.5]
"""

LAYOUT = RecordLayout("joint_command", command_dtype(3), "controller")


def _spec(tmp_path: Path, text: str, name: str) -> ExperimentSpec:
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return load_experiment(path)


def _options(**fields: object) -> RuntimeOptions:
    """Zenoh on loopback with generous start-up and stop times (a loaded machine).

    The arm publishes at 100 Hz (its host loop latches commands at 28 Hz; 250 Hz is the
    shared-memory default) and a joint reading counts as fresh for 5 arm periods (50 ms):
    the controller skips its step on an older one, and a message's trip through zenoh on a
    2-core machine at load 12 was measured to add up to ~40 ms to that age."""
    base: dict[str, object] = {
        "transport": "zenoh",
        "zenoh_listen": free_locator("tcp/127.0.0.1:0"),
        "arm_rate_hz": 100.0,
        "stall_periods": 5,
        "startup_timeout_s": 120.0,
        "stop_timeout_s": 10.0,
    }
    base.update(fields)
    return RuntimeOptions(**base)  # type: ignore[arg-type]


def _assert_reaches_both_goals(spec: ExperimentSpec, outcome: RunOutcome) -> None:
    """At the end of each goal's interval: status reached, x = FK(θ), x and p at the goal
    within 1e-3 (as the shared-memory system's test)."""
    for name, report in outcome.modules.items():
        print(
            f"{name}: ticks {report.loop.ticks}, missed {report.loop.missed}, extras "
            f"{dict(report.extras)}, messages dropped {report.messages_dropped}, late "
            f"{report.messages_late}, refused {report.messages_refused}"
        )
    assert outcome.ok, outcome.reason
    robot = spec.robot
    samples = Samples.read_csv(outcome.samples_path)
    for i, event in enumerate(spec.schedule):
        end = spec.schedule[i + 1].time_s if i + 1 < len(spec.schedule) else spec.duration_s + 1.0
        row = int(np.flatnonzero(samples["time"] < end - 1e-9)[-1])
        theta = samples.vector("theta")[row]
        x = samples.vector("x")[row]
        goal_x = robot.task.coordinates(event.goal.target_pose(robot))
        err_x = float(np.abs(x - goal_x).max())
        err_p = float(np.abs(samples.vector("p")[row] - event.goal.p).max())
        print(
            f"goal {i}: t = {samples['time'][row]:.2f} s, |x - x_G| = {err_x:.2e}, "
            f"|p - p_G| = {err_p:.2e}, status {StatusCode(int(samples['status'][row])).label}"
        )
        assert samples["status"][row] == StatusCode.REACHED
        np.testing.assert_allclose(x, robot.task.coordinates(robot.fk(theta)), atol=1e-9)
        assert err_x < 1e-3 and err_p < 1e-3
    for name, report in outcome.modules.items():
        assert report.phase == "finished", name
        assert report.messages_refused == 0, name
    assert all(key.startswith("selfmotion/") for key in outcome.segments)


# ----------------------------------------------------------------------------------------------
# the record rules, on one session


@pytest.fixture
def session() -> Iterator[object]:
    s = open_session("peer", (), (free_locator("tcp/127.0.0.1:0"),))
    try:
        yield s
    finally:
        s.close()  # type: ignore[attr-defined]


def _message(writer: ZenohRecord, values: list[float], count: int) -> bytes:
    buf = LAYOUT.empty()
    buf["count"] = count
    buf["values"] = values
    writer.write(buf)
    return writer._sent


def _with_seq(message: bytes, seq: int) -> bytes:
    header = np.frombuffer(message, MESSAGE_HEADER, count=1).copy()
    header["seq"] = seq
    return header.tobytes() + message[MESSAGE_HEADER.itemsize :]


def test_a_written_record_reads_back_with_its_sequence_number(session: object) -> None:
    """Two writes reach a reader on the key expression in order: it holds the second, version
    2, nothing dropped, late or refused; before any write it reads zeros (version 0)."""
    key = record_key("unit_rw", "command")
    writer = ZenohRecord(session, key, LAYOUT, writer=True)  # type: ignore[arg-type]
    reader = ZenohRecord(session, key, LAYOUT, writer=False)  # type: ignore[arg-type]
    reader.wait_connected(time.monotonic() + 10.0)
    got = reader.try_read()
    assert got is not None and int(got["count"]) == 0 and reader.version == 0
    for count in (1, 2):
        _message(writer, [0.1 * count, -0.5, 2.0], count)
    deadline = time.monotonic() + 10.0
    while reader.version < 2 and time.monotonic() < deadline:
        time.sleep(0.01)
    got = reader.try_read()
    assert got is not None
    print(f"read {got['values'].tolist()} at version {reader.version}")
    assert got["values"].tolist() == [0.2, -0.5, 2.0] and reader.version == 2
    assert (reader.dropped, reader.late, reader.refused) == (0, 0, 0)
    assert key == "selfmotion/unit_rw/command" and writer.version == 2


def test_sequence_numbers_count_dropped_and_late_messages(session: object) -> None:
    """After message 1, message 4 counts 2 dropped (2 and 3 never came); 3 arriving after it is
    late and refused (the value stays 4's); a repeat of 4 is late too."""
    key = record_key("unit_seq", "command")
    writer = ZenohRecord(session, key, LAYOUT, writer=True)  # type: ignore[arg-type]
    reader = ZenohRecord(session, "selfmotion/unit_seq/other", LAYOUT, writer=False)  # type: ignore[arg-type]
    first = _message(writer, [1.0, 1.0, 1.0], 1)
    fourth = _with_seq(_message(writer, [4.0, 4.0, 4.0], 4), 4)
    third = _with_seq(_message(writer, [3.0, 3.0, 3.0], 3), 3)
    assert reader.accept(first) and reader.accept(fourth)
    assert not reader.accept(third) and not reader.accept(fourth)
    got = reader.try_read()
    assert got is not None
    print(f"dropped {reader.dropped}, late {reader.late}, value {got['values'].tolist()}")
    assert (reader.dropped, reader.late, reader.refused) == (2, 2, 0)
    assert got["values"].tolist() == [4.0, 4.0, 4.0] and reader.version == 4


def test_a_message_of_another_layout_version_or_writer_is_refused_and_counted(
    session: object,
) -> None:
    """A message whose header states another LAYOUT_VERSION, another dtype (n = 4) or another
    writer token is refused and counted; the value held stays the last good one."""
    key = record_key("unit_layout", "command")
    writer = ZenohRecord(session, key, LAYOUT, writer=True)  # type: ignore[arg-type]
    reader = ZenohRecord(session, "selfmotion/unit_layout/r", LAYOUT, writer=False)  # type: ignore[arg-type]
    good = _message(writer, [1.0, 2.0, 3.0], 1)
    assert reader.accept(good)
    header = np.frombuffer(good, MESSAGE_HEADER, count=1).copy()
    header["layout_version"] = LAYOUT_VERSION + 1
    header["seq"] = 2
    other_version = header.tobytes() + good[MESSAGE_HEADER.itemsize :]
    assert not reader.accept(other_version)
    print(f"refused for: {reader._problem}")
    assert "layout version" in reader._problem
    wide = RecordLayout("joint_command", command_dtype(4), "controller")
    other = ZenohRecord(session, record_key("unit_layout", "wide"), wide, writer=True)  # type: ignore[arg-type]
    buf = wide.empty()
    buf["count"] = 5
    other.write(buf)
    assert not reader.accept(other._sent)
    header["layout_version"] = LAYOUT_VERSION
    header["token"] = int(header["token"][0]) + 1
    header["seq"] = 3
    assert not reader.accept(header.tobytes() + good[MESSAGE_HEADER.itemsize :])
    got = reader.try_read()
    assert got is not None
    print(f"refused {reader.refused}; value {got['values'].tolist()}")
    assert reader.refused == 3 and got["values"].tolist() == [1.0, 2.0, 3.0]


def test_a_reader_facing_only_another_layout_raises_before_ready(session: object) -> None:
    """A writer of a record with other dimensions (n = 4 instead of 3) answers the reader's
    query: wait_connected raises LayoutMismatchError saying the fields differ."""
    key = record_key("unit_mismatch", "command")
    wide = RecordLayout("joint_command", command_dtype(4), "controller")
    ZenohRecord(session, key, wide, writer=True)  # type: ignore[arg-type]
    reader = ZenohRecord(session, key, LAYOUT, writer=False)  # type: ignore[arg-type]
    with pytest.raises(LayoutMismatchError, match="fields differ"):
        reader.wait_connected(time.monotonic() + 10.0)


def test_a_record_has_one_writer_and_only_the_writer_handle_writes(session: object) -> None:
    """Opening a second writer on a key whose writer answers raises; a reader's handle
    refuses to write."""
    key = record_key("unit_single", "command")
    ZenohRecord(session, key, LAYOUT, writer=True)  # type: ignore[arg-type]
    with pytest.raises(RuntimeSystemError, match="already has a writer"):
        ZenohRecord(session, key, LAYOUT, writer=True)  # type: ignore[arg-type]
    reader = ZenohRecord(session, key, LAYOUT, writer=False)  # type: ignore[arg-type]
    with pytest.raises(RuntimeSystemError, match="not the writer"):
        reader.write(LAYOUT.empty())


def test_missing_zenoh_gives_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without the package, asking for the transport says which extra to install."""
    monkeypatch.setitem(sys.modules, "zenoh", None)
    with pytest.raises(RuntimeSystemError, match=r"selfmotion\[zenoh\]"):
        import_zenoh()


@pytest.mark.parametrize(
    ("fields", "match"),
    [
        ({"transport": "udp"}, "transport must be"),
        ({"transport": "zenoh", "zenoh_mode": "client"}, "needs a router"),
        ({"transport": "zenoh", "zenoh_connect": ("127.0.0.1:7447",)}, "locator"),
        ({"transport": "zenoh", "system_id": "a/b"}, "system_id"),
        ({"transport": "zenoh", "remote_modules": ("arm", "arm")}, "twice"),
        ({"transport": "zenoh", "remote_modules": ("hand",)}, "remote_modules"),
        ({"remote_modules": ("arm",)}, "need transport = 'zenoh'"),
    ],
)
def test_transport_options_are_checked(fields: dict[str, object], match: str) -> None:
    """Bad transport options are refused when built, saying what was expected."""
    with pytest.raises(OptionsError, match=match):
        RuntimeOptions(**fields)  # type: ignore[arg-type]


# ----------------------------------------------------------------------------------------------
# the system over zenoh


@pytest.mark.slow
def test_two_goal_run_over_zenoh_in_peer_mode_reaches_its_goals(tmp_path: Path) -> None:
    """Five processes, zenoh peers on loopback (no router): the run completes and both goals
    are reached as on shared memory; no message is refused."""
    spec = _spec(tmp_path, TWO_GOALS, "two_goals")
    outcome = run_processes(spec, tmp_path / "run", _options())
    _assert_reaches_both_goals(spec, outcome)


ROUTER_SCRIPT = """
import sys, zenoh, json
config = zenoh.Config()
config.insert_json5("mode", '"router"')
config.insert_json5("listen/endpoints", json.dumps([sys.argv[1]]))
config.insert_json5("scouting/multicast/enabled", "false")
session = zenoh.open(config)
print("ready", flush=True)
sys.stdin.read()
session.close()
"""


@contextlib.contextmanager
def _router(locator: str) -> Iterator[str]:
    """A zenoh router on ``locator``: ``zenohd`` if installed, else a session in router mode in
    its own process.  Yields which one."""
    zenohd = shutil.which("zenohd")
    if zenohd is not None:
        cmd = [zenohd, "--no-multicast-scouting", "-l", locator]
        kind = "zenohd"
    else:
        cmd = [sys.executable, "-c", ROUTER_SCRIPT, locator]
        kind = "zenoh session in router mode"
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        if zenohd is None:
            assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        yield kind
    finally:
        if proc.stdin is not None:
            proc.stdin.close()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.mark.slow
def test_two_goal_run_through_a_router_reaches_its_goals(tmp_path: Path) -> None:
    """Every session (launcher and modules) a client of a router the test starts on loopback:
    the two-goal run completes and reaches both goals."""
    spec = _spec(tmp_path, TWO_GOALS, "two_goals_router")
    locator = free_locator("tcp/127.0.0.1:0")
    with _router(locator) as kind:
        print(f"router: {kind} at {locator}")
        options = _options(zenoh_mode="client", zenoh_connect=(locator,))
        outcome = run_processes(spec, tmp_path / "run", options)
    _assert_reaches_both_goals(spec, outcome)


@pytest.mark.slow
def test_an_arm_module_started_by_hand_with_connect_joins_the_run(tmp_path: Path) -> None:
    """``selfmotion module arm FILE --connect tcp/127.0.0.1:PORT --system-id ID`` in a separate
    process is the arm of a run whose launcher leaves it out (remote_modules): the run
    completes, both goals are reached and the module exits 0."""
    spec = _spec(tmp_path, TWO_GOALS, "two_goals_remote")
    options = _options(system_id=f"remote_{os.getpid()}", remote_modules=("arm",))
    command = [
        sys.executable,
        "-c",
        "from selfmotion.cli import main; raise SystemExit(main())",
        "module",
        "arm",
        str(tmp_path / "two_goals_remote.toml"),
        "--connect",
        options.zenoh_listen,
        "--system-id",
        options.system_id,
        "--listen",
        "tcp/127.0.0.1:0",
    ]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1] / "src")}
    module = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, text=True)
    try:
        outcome = run_processes(spec, tmp_path / "run", options)
        out, _ = module.communicate(timeout=60)
    finally:
        if module.poll() is None:
            module.kill()
            module.wait()
    print(f"module: exit {module.returncode}, said {out.strip()!r}")
    assert module.returncode == 0 and "arm: finished" in out
    assert outcome.modules["arm"].exit_code is None  # not the launcher's child
    _assert_reaches_both_goals(spec, outcome)


def _at_time(start_s: float, action: Callable[[], None]) -> threading.Thread:
    def run() -> None:
        time.sleep(max(start_s - time.monotonic(), 0.0))
        action()

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


@pytest.mark.slow
def test_killing_the_controller_over_zenoh_makes_the_relay_stop_the_arm(tmp_path: Path) -> None:
    """SIGKILL the controller during a long self-motion, once the test's own zenoh session
    reads the arm moving faster than 0.1 rad/s (after 0.5 s): the arm receives the relay's
    watchdog stop (mode stop, stale) sent at most 3 relay periods (N + 1, N = stale_periods)
    after the last controller command forwarded — widened only by the relay's own reported
    skipped ticks and period error — and, once the arm holds it (latched within one host
    period, decayed over 10 τ), the joints are at rest (< 1e-3 rad/s); the run ends non-zero
    naming the controller."""
    spec = _spec(tmp_path, LONG_SWING, "long_swing")
    options = _options(failure_grace_s=0.6, system_id=f"kill_{os.getpid()}")
    robot = spec.robot
    joints_layout = system_layouts(robot.n, robot.m, robot.n - robot.m)[JOINTS]
    killed: dict[str, float] = {}
    holder: dict[str, object] = {}

    def kill_controller(started: StartedSystem) -> None:
        sess = open_session("peer", (options.zenoh_listen,), ())
        holder["session"] = sess
        key = record_key(options.system_id, JOINTS)
        reader = ZenohRecord(sess, key, joints_layout, writer=False)

        def watch() -> None:
            while True:
                now = time.monotonic() - started.t0_s
                reading = reader.try_read()
                moving = reading is not None and np.abs(reading["theta_dot"]).max() > 0.1
                if (now > 0.5 and moving) or now > 2.5:
                    os.kill(started.pids["controller"], signal.SIGKILL)
                    killed["t"] = time.monotonic() - started.t0_s
                    return
                time.sleep(0.005)

        threading.Thread(target=watch, daemon=True).start()

    try:
        outcome = run_processes(spec, tmp_path / "run", options, on_started=kill_controller)
    finally:
        if "session" in holder:
            holder["session"].close()  # type: ignore[attr-defined]
    print(f"controller killed at {killed['t']:.2f} s")
    assert outcome.exit_code == EXIT_MODULE_FAILED and outcome.failed_module == "controller"
    relay = outcome.modules["relay"]
    assert relay.extras["stale"] == 1 and relay.extras["stale_events"] >= 1
    joints = Samples.read_csv(outcome.joints_path)
    t = joints["time"]
    rates = np.abs(joints.vector("theta_dot"))
    t_kill = killed["t"]
    before = (t < t_kill) & (t > t_kill - 0.2)
    assert rates[before].max() > 0.05  # the arm was moving when the controller died
    stopped = (
        (joints["received_stale"] == 1) & (joints["received_mode"] == ModeCode.STOP) & (t >= t_kill)
    )
    first = int(np.flatnonzero(stopped)[0])
    sent_s = joints["received_stale_since"][first]
    last_command_s = joints["received_source_time"][first]
    period = 1.0 / options.relay_rate_hz
    bound = (
        options.stale_periods + 1 + relay.loop.skipped
    ) * period + relay.loop.period_error_max_s
    print(
        f"stop sent {(sent_s - last_command_s) * 1e3:.1f} ms after the last command; bound "
        f"{bound * 1e3:.1f} ms ({options.stale_periods + 1} relay periods + the relay's "
        f"{relay.loop.skipped} skipped ticks and {relay.loop.period_error_max_s * 1e3:.1f} ms "
        "period error)"
    )
    assert last_command_s <= t_kill + 1e-3
    assert sent_s - last_command_s <= bound
    # From when the recorder saw the arm hold the stop (zenoh carried it there after sent_s).
    settle = (
        t[first]
        + 1.0 / spec.arm_options.host_rate_hz
        + 10 * spec.arm_options.velocity_time_constant_s
    )
    rest = t >= settle
    assert rest.sum() >= 3
    print(f"max joint rate at rest: {rates[rest].max():.2e} rad/s")
    assert rates[rest].max() < 1e-3


@pytest.mark.slow
def test_late_dropped_and_foreign_messages_are_counted_in_the_relays_state(
    tmp_path: Path,
) -> None:
    """1 s into the two-goal run the test's own session, copying the newest command message
    of the controller (same token), publishes it again (late: its number was taken), then with
    its number advanced by 10 (the messages between never came: dropped; the controller's
    own that then arrive are late), then with another layout version (refused).  The relay's
    state counts each kind (≥ 1); the run still completes."""
    spec = _spec(tmp_path, TWO_GOALS, "two_goals_inject")
    options = _options(system_id=f"inject_{os.getpid()}")
    zenoh = import_zenoh()
    key = record_key(options.system_id, "command")
    injected: dict[str, int] = {}
    holder: dict[str, object] = {}

    def inject(started: StartedSystem) -> None:
        sess = open_session("peer", (options.zenoh_listen,), ())
        holder["session"] = sess
        sub = sess.declare_subscriber(key, zenoh.handlers.FifoChannel(4096))
        holder["sub"] = sub

        def act() -> None:
            newest = None
            while (sample := sub.try_recv()) is not None:
                newest = sample.payload.to_bytes()
            if newest is None:
                newest = sub.recv().payload.to_bytes()
            header = np.frombuffer(newest, MESSAGE_HEADER, count=1).copy()
            seq = int(header["seq"][0])
            sess.put(key, newest)  # late: the relay took this number already
            sess.put(key, _with_seq(newest, seq + 10))  # dropped: 9 numbers skipped
            header["layout_version"] = LAYOUT_VERSION + 1
            header["seq"] = seq + 11
            sess.put(key, header.tobytes() + newest[MESSAGE_HEADER.itemsize :])  # refused
            injected["seq"] = seq

        _at_time(started.t0_s + 1.0, act)

    try:
        outcome = run_processes(spec, tmp_path / "run", options, on_started=inject)
    finally:
        if "session" in holder:
            holder["session"].close()  # type: ignore[attr-defined]
    assert outcome.ok, outcome.reason
    relay = outcome.modules["relay"]
    print(
        f"injected after command {injected.get('seq')}: relay counts dropped "
        f"{relay.messages_dropped}, late {relay.messages_late}, refused "
        f"{relay.messages_refused}"
    )
    assert "seq" in injected
    assert relay.messages_late >= 1
    assert relay.messages_dropped >= 1
    assert relay.messages_refused >= 1
    assert math.isfinite(relay.loop.period_error_max_s)


def test_the_runtime_imports_zenoh_only_when_the_transport_is_used() -> None:
    """``import selfmotion.runtime`` (and building zenoh options) leaves the zenoh package
    unloaded: the extra is imported lazily, when a zenoh run opens its sessions."""
    code = (
        "import sys, selfmotion.runtime as r; r.RuntimeOptions(transport='zenoh'); "
        "assert 'zenoh' not in sys.modules, 'zenoh imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_cli_flags_map_to_the_runtime_options() -> None:
    """``selfmotion run … --processes --transport zenoh --connect R --remote arm --system-id S``
    gives RuntimeOptions with the zenoh transport, client mode through R, the arm left out."""
    from selfmotion.cli import _parser, _runtime_options

    words = ["run", "x.toml", "--out", "o", "--processes", "--transport", "zenoh"]
    words += ["--connect", "tcp/127.0.0.1:7447", "--remote", "arm", "--system-id", "lab1"]
    options = _runtime_options(_parser().parse_args(words))
    print(options)
    assert options.transport == "zenoh" and options.zenoh_mode == "client"
    assert options.zenoh_connect == ("tcp/127.0.0.1:7447",)
    assert options.remote_modules == ("arm",) and options.system_id == "lab1"
    plain = _runtime_options(_parser().parse_args(["run", "x.toml", "--out", "o", "--processes"]))
    assert plain.transport == "shared_memory" and plain.remote_modules == ()
