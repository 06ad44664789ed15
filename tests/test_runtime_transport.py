"""The transport interface (selfmotion.runtime.transport, records): the launcher's side makes a
run's records, a module opens them from the endpoint it is handed, and the same calls carry a
record on shared memory and on zenoh."""

from __future__ import annotations

import pickle
import time

import pytest

from selfmotion.errors import RuntimeSystemError
from selfmotion.runtime import Record, RuntimeOptions
from selfmotion.runtime.launcher import make_transport
from selfmotion.runtime.layout import COMMAND, CONTROL, system_layouts


def _options(name: str) -> RuntimeOptions:
    if name == "zenoh":
        pytest.importorskip("zenoh", reason="the zenoh transport needs the 'zenoh' extra")
    return RuntimeOptions(transport=name)  # type: ignore[arg-type]


@pytest.mark.parametrize("name", ["shared_memory", "zenoh"])
def test_a_module_writes_through_its_endpoint_and_the_launcher_reads_it(name: str) -> None:
    """The launcher's transport makes the records; a module opens them from the (picklable)
    endpoint as the controller: its command write reaches the launcher's handle, version 1;
    the launcher's control write reaches the module; a reader's handle cannot write; no
    message is counted as dropped, late or refused."""
    layouts = system_layouts(7, 6, 1)
    transport = make_transport(_options(name), f"smrt_unit_{name}_{time.monotonic_ns()}")
    launcher = transport.open(layouts)
    try:
        endpoint = pickle.loads(pickle.dumps(transport.endpoint()))
        module = endpoint.open("controller", layouts)
        try:
            command, control = module[COMMAND], launcher[CONTROL]
            seen_command, seen_control = launcher[COMMAND], module[CONTROL]
            assert isinstance(command, Record) and isinstance(seen_command, Record)
            module.wait_connected(30.0)
            launcher.wait_connected(30.0)
            buf = command.layout.empty()
            buf["count"] = 7
            buf["values"] = [0.5] * 7
            command.write(buf)
            ctl = control.layout.empty()
            ctl["duration_s"] = 3.0
            control.write(ctl)
            deadline = time.monotonic() + 10.0
            while seen_command.version < 1 and time.monotonic() < deadline:
                time.sleep(0.005)
            got = seen_command.try_read()
            assert got is not None and int(got["count"]) == 7 and seen_command.version == 1
            while float(module[CONTROL].try_read()["duration_s"]) != 3.0:  # type: ignore[index]
                assert time.monotonic() < deadline
                time.sleep(0.005)
            print(
                f"{name}: command {got['values'].tolist()} read as version {seen_command.version}"
            )
            with pytest.raises(RuntimeSystemError, match="not the writer"):
                seen_control.write(ctl)
            assert module.message_counts() == (0, 0, 0)
        finally:
            module.close()
    finally:
        launcher.close()
        transport.release()
