"""Shared-memory records, the sequence lock and fixed-rate loop accounting (selfmotion.runtime).

Run time: a few seconds (the cross-process stress test takes most of it: process start-up and
as many writes as its readers need; the rest is in-process, the loop tests on fake clocks).
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import secrets
import time
from collections.abc import Iterator
from multiprocessing import shared_memory
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from selfmotion.errors import InvalidInputError, RuntimeSystemError
from selfmotion.runtime.layout import (
    LAYOUT_VERSION,
    MODULES,
    PERIOD_ERROR_BINS,
    PERIOD_ERROR_EDGES_S,
    LayoutMismatchError,
    RecordLayout,
    command_dtype,
    module_state_dtype,
    system_layouts,
)
from selfmotion.runtime.loops import FixedRateLoop, LoopReport, histogram_bin, histogram_quantile
from selfmotion.runtime.seqlock import HEADER_DTYPE, RecordReader, SeqlockRecord, segment_size

# ----------------------------------------------------------------------------------------------
# helpers


def _name(tag: str) -> str:
    return f"smrt_test_{os.getpid()}_{secrets.token_hex(3)}_{tag}"


@pytest.fixture
def created() -> Iterator[list[SeqlockRecord]]:
    """Records created by a test; closed and unlinked afterwards."""
    made: list[SeqlockRecord] = []
    yield made
    for rec in made:
        rec.close()
        rec.unlink()


def _create(
    made: list[SeqlockRecord], layout: RecordLayout, writer: str | None = None
) -> SeqlockRecord:
    rec = SeqlockRecord.create(_name(layout.kind), layout, writer=writer)
    made.append(rec)
    return rec


def _shm_exists(name: str) -> bool:
    return os.path.exists(f"/dev/shm/{name}")


CMD3 = RecordLayout("joint_command", command_dtype(3), "controller")

#: The stress record: values[i] = c + i, neg = −values, tail = c, for one write count c.
STRESS_N = 512
STRESS = RecordLayout(
    "stress",
    np.dtype(
        [
            ("count", "u8"),
            ("values", "f8", (STRESS_N,)),
            ("neg", "f8", (STRESS_N,)),
            ("tail", "u8"),
            ("done", "u1"),
        ],
        align=True,
    ),
    "writer",
)


def _stress_invariant_holds(rec: Any) -> bool:
    c = int(rec["count"])
    ramp = c + np.arange(STRESS_N, dtype=np.float64)
    return bool(
        np.array_equal(rec["values"], ramp)
        and np.array_equal(rec["neg"], -ramp)
        and int(rec["tail"]) == c
    )


# ----------------------------------------------------------------------------------------------
# layouts


def test_system_layouts_have_one_writer_each_and_distinct_digests() -> None:
    """Every record of a run names exactly one writer (a module or the launcher), every module
    writes its own state record, and no two record layouts share a digest."""
    layouts = system_layouts(7, 6, 1)
    writers = {layout.writer for layout in layouts.values()}
    assert writers <= set(MODULES) | {"launcher"}
    for module in MODULES:
        assert layouts[f"status_{module}"].writer == module
    digests = [layout.digest for layout in layouts.values()]
    assert len(set(digests)) == len(digests)


def test_layout_digest_depends_on_robot_dimensions_and_nothing_else() -> None:
    """The same dimensions give the same digest (two processes agree); other n, m or k do not."""
    a = system_layouts(7, 6, 1)
    assert all(a[k].digest == v.digest for k, v in system_layouts(7, 6, 1).items())
    for dims in ((6, 6, 0), (7, 3, 4), (8, 6, 2)):
        other = system_layouts(*dims)
        assert a["state"].digest != other["state"].digest


def test_payload_fields_are_naturally_aligned() -> None:
    """Every field of every record starts at a multiple of its scalar size (align=True), so the
    seq word and the f8 fields are single aligned accesses."""
    for layout in system_layouts(7, 6, 1).values():
        for name in layout.dtype.names or ():
            dt, offset = layout.dtype.fields[name][:2]
            assert offset % dt.base.alignment == 0, (layout.kind, name)


def test_module_state_dtype_rejects_unknown_module() -> None:
    """Asking for the state layout of a module that does not exist is an error."""
    with pytest.raises(RuntimeSystemError, match="unknown module"):
        module_state_dtype("planner")


# ----------------------------------------------------------------------------------------------
# seqlock: single process


@settings(max_examples=25, deadline=None)
@given(n=st.integers(1, 9), data=st.data())
def test_written_record_reads_back_exactly(n: int, data: st.DataObject) -> None:
    """A record written through the seqlock reads back bit-identical, and version counts writes."""
    layout = RecordLayout("joint_command", command_dtype(n), "controller")
    rec = SeqlockRecord.create(_name("rt"), layout, writer="controller")
    try:
        assert rec.version == 0
        floats = st.floats(allow_nan=False, allow_infinity=False, width=64)
        writes = data.draw(st.integers(1, 4))
        for i in range(writes):
            buf = layout.empty()
            buf["count"] = data.draw(st.integers(0, 2**63))
            buf["time_s"] = data.draw(floats)
            buf["mode"] = data.draw(st.integers(-(2**31), 2**31 - 1))
            buf["values"] = data.draw(st.lists(floats, min_size=n, max_size=n))
            rec.write(buf)
            got = rec.try_read()
            assert got is not None
            assert got.tobytes() == buf.tobytes()
            assert rec.version == i + 1
    finally:
        rec.close()
        rec.unlink()


def test_reader_refuses_a_record_while_a_write_is_in_progress(created: list[SeqlockRecord]) -> None:
    """Mid-write (seq odd) the payload really is torn — the cross-field invariant fails on a raw
    copy — and try_read returns None instead of that copy; after the write it returns the new
    record.  This is what the stress test relies on: the invariant detects tearing."""
    rec = _create(created, STRESS, writer="writer")
    buf = STRESS.empty()
    buf["count"] = 5
    buf["values"] = 5 + np.arange(STRESS_N)
    buf["neg"] = -buf["values"]
    buf["tail"] = 5
    rec.write(buf)
    payload = rec.begin_write()
    payload["count"] = 6
    payload["values"][: STRESS_N // 2] = 6 + np.arange(STRESS_N // 2)
    assert not _stress_invariant_holds(payload.copy())
    assert rec.try_read(max_attempts=50) is None
    reader = RecordReader(rec, max_attempts=50)
    assert not reader.refresh() and reader.failures == 1
    payload["values"] = 6 + np.arange(STRESS_N)
    payload["neg"] = -payload["values"]
    payload["tail"] = 6
    rec.end_write()
    got = rec.try_read()
    assert got is not None and int(got["count"]) == 6 and _stress_invariant_holds(got)
    assert reader.refresh() and int(reader.value["count"]) == 6


def test_writing_body_that_raises_republishes_the_previous_record(
    created: list[SeqlockRecord],
) -> None:
    """If the body of ``with rec.writing()`` raises after writing half a record, the exception
    propagates, seq ends even and advanced, and a reader gets the previous record byte for byte
    (the stress invariant holds), never the half-written one."""
    rec = _create(created, STRESS, writer="writer")
    buf = STRESS.empty()
    buf["count"] = 5
    buf["values"] = 5 + np.arange(STRESS_N)
    buf["neg"] = -buf["values"]
    buf["tail"] = 5
    rec.write(buf)
    before = rec.version

    class _BodyError(Exception):
        pass

    with pytest.raises(_BodyError), rec.writing() as payload:
        payload["count"] = 6
        payload["values"][: STRESS_N // 2] = 6 + np.arange(STRESS_N // 2)
        raise _BodyError
    assert rec.version == before + 1
    got = rec.try_read(max_attempts=50)
    assert got is not None and _stress_invariant_holds(got)
    assert got.tobytes() == buf.tobytes()


def test_writer_killed_mid_write_makes_read_raise_not_hang(created: list[SeqlockRecord]) -> None:
    """A seq stuck odd (the writer died mid-write) gives TornReadError from read() within its
    timeout, and a new writer attaching later resumes with an even seq."""
    from selfmotion.runtime.seqlock import TornReadError

    rec = _create(created, CMD3, writer="controller")
    rec.begin_write()
    with pytest.raises(TornReadError, match="writer died mid-write"):
        rec.read(timeout_s=0.05)
    rec2 = SeqlockRecord.attach(rec.name, CMD3, writer="controller")
    try:
        rec2.write(CMD3.empty())
        assert rec2.try_read() is not None
    finally:
        rec2.close()


def test_only_the_writer_handle_may_write(created: list[SeqlockRecord]) -> None:
    """A handle opened without the writer role cannot write; claiming another module's record
    as writer is refused on create and on attach."""
    rec = _create(created, CMD3)
    with pytest.raises(RuntimeSystemError, match="not the writer"):
        rec.write(CMD3.empty())
    with pytest.raises(RuntimeSystemError, match="not the writer"):
        rec.begin_write()
    with pytest.raises(RuntimeSystemError, match="written by 'controller'"):
        SeqlockRecord.create(_name("w"), CMD3, writer="relay")
    with pytest.raises(LayoutMismatchError, match="written by 'controller', not 'relay'"):
        SeqlockRecord.attach(rec.name, CMD3, writer="relay")


def test_attach_checks_layout_version_kind_and_fields(created: list[SeqlockRecord]) -> None:
    """Attaching with another robot's dimensions, another kind, or to a segment whose header
    carries another LAYOUT_VERSION, or to a segment that is not a record, raises
    LayoutMismatchError naming the difference."""
    rec = _create(created, CMD3, writer="controller")
    with pytest.raises(LayoutMismatchError, match="fields differ"):
        SeqlockRecord.attach(
            rec.name, RecordLayout("joint_command", command_dtype(4), "controller")
        )
    with pytest.raises(LayoutMismatchError, match="holds a 'joint_command' record"):
        SeqlockRecord.attach(rec.name, RecordLayout("host_command", command_dtype(3), "relay"))
    raw = shared_memory.SharedMemory(name=rec.name)
    try:
        assert raw.buf is not None
        header = np.ndarray((), HEADER_DTYPE, buffer=raw.buf)
        header["layout_version"] = LAYOUT_VERSION + 1
        del header
        with pytest.raises(LayoutMismatchError, match=f"layout version {LAYOUT_VERSION + 1}"):
            SeqlockRecord.attach(rec.name, CMD3)
    finally:
        raw.close()
    foreign = shared_memory.SharedMemory(
        name=_name("foreign"), create=True, size=segment_size(CMD3)
    )
    try:
        with pytest.raises(LayoutMismatchError, match="not a selfmotion runtime record"):
            SeqlockRecord.attach(foreign.name, CMD3)
    finally:
        foreign.close()
        foreign.unlink()


def test_only_the_creator_unlinks_and_unlink_removes_the_segment() -> None:
    """An attached handle may not unlink; the creator's unlink removes the name from /dev/shm
    and is idempotent."""
    rec = SeqlockRecord.create(_name("ul"), CMD3)
    other = SeqlockRecord.attach(rec.name, CMD3)
    with pytest.raises(RuntimeSystemError, match="only the creating process"):
        other.unlink()
    other.close()
    assert _shm_exists(rec.name)
    rec.close()
    rec.unlink()
    rec.unlink()
    assert not _shm_exists(rec.name)


# ----------------------------------------------------------------------------------------------
# seqlock: cross-process stress


#: Each stress reader reads until it has seen this many versions (and made STRESS_READS reads).
STRESS_VERSIONS = 200
STRESS_READS = 1000
#: The writer's bound: it stops after this many writes even if the readers are not satisfied.
STRESS_MAX_WRITES = 2_000_000


def _stress_reader(name: str, ready: Any, satisfied: Any, results: Any) -> None:
    rec = SeqlockRecord.attach(name, STRESS)
    reads = torn = backwards = retries = 0
    seen: set[int] = set()
    last = -1
    out = STRESS.empty()
    ready.set()
    while True:
        got = rec.try_read(out, max_attempts=1)
        if got is None:
            retries += 1
            continue
        reads += 1
        c = int(got["count"])
        if not _stress_invariant_holds(got):
            torn += 1
        if c < last:
            backwards += 1
        last = c
        seen.add(c)
        if reads >= STRESS_READS and len(seen) >= STRESS_VERSIONS:
            satisfied.set()
        if int(got["done"]):
            break
    rec.close()
    results.put(
        {
            "reads": reads,
            "torn": torn,
            "backwards": backwards,
            "retries": retries,
            "distinct": len(seen),
        }
    )


def _stress_writer(name: str, satisfied: list[Any], results: Any) -> None:
    rec = SeqlockRecord.attach(name, STRESS, writer="writer")
    buf = STRESS.empty()
    ramp = np.arange(STRESS_N, dtype=np.float64)
    writes = 0
    start = time.monotonic()
    while True:
        writes += 1
        buf["count"] = writes
        buf["values"] = writes + ramp
        buf["neg"] = -(writes + ramp)
        buf["tail"] = writes
        done = writes >= STRESS_MAX_WRITES or (
            writes % 256 == 0 and all(e.is_set() for e in satisfied)
        )
        if done:
            buf["done"] = 1
        rec.write(buf)
        if done:
            break
    rec.close()
    results.put({"writes": writes, "elapsed": time.monotonic() - start})


def test_seqlock_readers_never_see_a_torn_record_under_a_fast_writer() -> None:
    """One writer process rewrites a 8 KB record (values = c + i, neg = −values, tail = c) as
    fast as it can while two reader processes check the cross-field invariant on every
    consistent read: zero torn reads and counts never go backwards.  The writer keeps writing
    until each reader has made ≥ 1000 reads and seen ≥ 200 different versions (so every reader
    really read while the writer was writing), bounded at 2·10⁶ writes.  How fast it writes is
    the machine's business (benchmarks/bench_runtime.py --seqlock reports the rate)."""
    ctx = mp.get_context("spawn")
    rec = SeqlockRecord.create(_name("stress"), STRESS, writer="writer")
    try:
        initial = STRESS.empty()  # count 0 satisfies the invariant too
        initial["values"] = np.arange(STRESS_N)
        initial["neg"] = -initial["values"]
        rec.write(initial)
        results = ctx.Queue()
        readies = [ctx.Event() for _ in range(2)]
        satisfied = [ctx.Event() for _ in range(2)]
        readers = [
            ctx.Process(target=_stress_reader, args=(rec.name, r, ok, results), daemon=True)
            for r, ok in zip(readies, satisfied, strict=True)
        ]
        for p in readers:
            p.start()
        for r in readies:
            assert r.wait(60), "reader did not start"
        writer = ctx.Process(
            target=_stress_writer, args=(rec.name, satisfied, results), daemon=True
        )
        writer.start()
        got = [results.get(timeout=120) for _ in range(3)]
        for p in [*readers, writer]:
            p.join(10)
            assert p.exitcode == 0
    finally:
        rec.close()
        rec.unlink()
    (w,) = [g for g in got if "writes" in g]
    rs = [g for g in got if "reads" in g]
    assert w["writes"] < STRESS_MAX_WRITES, w  # the readers were satisfied before the bound
    for r in rs:
        assert r["torn"] == 0, r
        assert r["backwards"] == 0, r
        assert r["reads"] >= STRESS_READS and r["distinct"] >= STRESS_VERSIONS, r


# ----------------------------------------------------------------------------------------------
# loops: fake clock


class FakeTime:
    """A clock that only moves when the loop sleeps (by ``overshoot_s`` more than asked) or
    when the test says work took time."""

    def __init__(self, start: float = 100.0, overshoot_s: float = 0.0) -> None:
        self.now = start
        self.overshoot_s = overshoot_s

    def clock(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.now += seconds + self.overshoot_s

    def work(self, seconds: float) -> None:
        self.now += seconds


def test_loop_deadlines_are_absolute_so_sleep_overshoot_does_not_accumulate() -> None:
    """With every sleep overshooting by 0.3 ms and 2 ms of work per tick, tick k still wakes at
    t0 + k·T + 0.3 ms for k up to 5000 (no drift), lateness is 0.3 ms, the period error is
    zero, and nothing is missed."""
    t = FakeTime(overshoot_s=3e-4)
    loop = FixedRateLoop(100.0, 100.5, clock=t.clock, sleep=t.sleep)
    for k in range(5000):
        tick = loop.wait()
        assert tick is not None and tick.index == k
        assert tick.deadline_s == pytest.approx(100.5 + k / 100.0, abs=1e-12)
        assert tick.woke_s == pytest.approx(tick.deadline_s + 3e-4, abs=1e-9)
        t.work(0.002)
    report = loop.report()
    assert report.missed == 0 and report.ticks == 5000
    assert report.max_lateness_s == pytest.approx(3e-4, abs=1e-9)
    assert report.period_error_max_s < 1e-9
    assert report.period_error_samples == 4999
    assert int(loop.counts[0]) == 4999  # all below 1 µs


def test_loop_counts_overruns_and_skipped_ticks_as_missed_deadlines() -> None:
    """At 100 Hz (T = 10 ms) from t0 = 0, with 1 ms of work except 15 ms at tick 3 and 35 ms at
    tick 6 (worked out by hand): tick 3 overruns and tick 4 runs late at 45 ms; tick 6 overruns
    past two releases, so ticks 7 and 8 are skipped and tick 9 runs at 95 ms.  Overruns 2,
    skipped 2, missed 4; period errors 5 ms at ticks 4, 5, 9 and 10 (e.g. tick 9:
    |(95 − 60) − 3·10| ms), zero at the other five; lateness at most 5 ms."""
    t = FakeTime(start=0.0)
    loop = FixedRateLoop(100.0, 0.0, clock=t.clock, sleep=t.sleep)
    work = {3: 0.015, 6: 0.035}
    ran = []
    woke = []
    while len(ran) < 10:
        tick = loop.wait()
        assert tick is not None
        ran.append(tick.index)
        woke.append(tick.woke_s)
        t.work(work.get(tick.index, 0.001))
    assert ran == [0, 1, 2, 3, 4, 5, 6, 9, 10, 11]
    assert woke == pytest.approx([0.0, 0.01, 0.02, 0.03, 0.045, 0.05, 0.06, 0.095, 0.10, 0.11])
    report = loop.report()
    assert (report.overruns, report.skipped, report.missed) == (2, 2, 4)
    assert report.max_lateness_s == pytest.approx(0.005)
    assert report.period_error_max_s == pytest.approx(0.005)
    assert report.period_error_rms_s == pytest.approx(math.sqrt(4 * 0.005**2 / 9))
    five_ms = histogram_bin(0.005)
    assert int(loop.counts[five_ms]) == 4
    assert int(loop.counts[0]) == 5
    assert report.missed_fraction == pytest.approx(4 / 12)


@settings(max_examples=200, deadline=None)
@given(
    rate_hz=st.sampled_from([20.0, 60.0, 250.0, 1000.0]),
    duration_s=st.floats(0.0, 2.0),
    start_s=st.floats(-0.05, 0.05),
    stalls=st.lists(st.tuples(st.integers(0, 2000), st.floats(0.0, 0.5)), max_size=6),
)
def test_loop_with_a_last_index_accounts_for_every_scheduled_tick(
    rate_hz: float, duration_s: float, start_s: float, stalls: list[tuple[int, float]]
) -> None:
    """A loop with last_index L, whatever stalls its ticks suffer (up to 0.5 s, also at or past
    the end), returns increasing indices ending exactly at L, then None: ticks + skipped = L + 1
    (no tick lost at the end and none counted beyond it)."""
    t = FakeTime(start=start_s)
    last = math.floor(duration_s * rate_hz + 1e-9)
    loop = FixedRateLoop(rate_hz, 0.0, clock=t.clock, sleep=t.sleep, last_index=last)
    stall_at = dict(stalls)
    ran = []
    while (tick := loop.wait()) is not None:
        ran.append(tick.index)
        t.work(1e-5 + stall_at.get(tick.index, 0.0))
    assert ran == sorted(set(ran)) and ran[-1] == last
    assert loop.ticks + loop.skipped == last + 1
    assert loop.wait() is None


def test_a_sleep_that_ends_past_later_releases_runs_the_latest_of_them() -> None:
    """At 20 Hz, a sleep towards tick 21 (1.05 s) that returns at 2.01 s (the process was
    stopped while asleep) runs tick 40 (2.00 s), the latest release, not tick 21 with data of
    2.01 s: ticks 21–39 count as skipped and the lateness is 10 ms."""
    t = FakeTime(start=0.0)
    loop = FixedRateLoop(20.0, 0.0, clock=t.clock, sleep=t.sleep, last_index=100)
    for _ in range(21):
        tick = loop.wait()
        t.work(1e-3)
    t.overshoot_s = 2.01 - 1.05
    tick = loop.wait()
    assert tick is not None and tick.index == 40 and tick.woke_s == pytest.approx(2.01)
    assert loop.skipped == 19
    assert loop.max_lateness_s == pytest.approx(0.01)


def test_a_stop_seen_on_waking_ends_the_loop_without_counting_that_tick() -> None:
    """wait(stop) asks stop() after the sleep: once it says yes the loop returns None and the
    tick it woke for is not counted, so ticks are the ticks run (7 here)."""
    t = FakeTime(start=0.0)
    loop = FixedRateLoop(100.0, 0.0, clock=t.clock, sleep=t.sleep, last_index=50)
    ran: list[int] = []

    def stop() -> bool:
        return len(ran) >= 7

    while (tick := loop.wait(stop)) is not None:
        ran.append(tick.index)
        t.work(1e-3)
    assert ran == list(range(7)) and loop.ticks == 7 and loop.last_index == 6 and not loop.finished


def test_loop_spins_the_last_part_of_its_wait() -> None:
    """With spin_s = 100 µs the loop asks the sleep for 100 µs less than the time to the
    release and polls the clock for the rest: it wakes within one clock read (10 µs here) of
    every deadline, whatever the sleep's 60 µs overshoot."""

    class SpinTime(FakeTime):
        def clock(self) -> float:
            self.now += 1e-5
            return self.now

    t = SpinTime(start=0.0, overshoot_s=6e-5)
    asked: list[float] = []

    def sleep(seconds: float) -> None:
        asked.append(seconds)
        t.sleep(seconds)

    loop = FixedRateLoop(1000.0, 0.0, clock=t.clock, sleep=sleep, spin_s=1e-4)
    for _ in range(200):
        tick = loop.wait()
        assert tick is not None
        assert 0.0 <= tick.woke_s - tick.deadline_s <= 1e-5 + 1e-12
        t.work(3e-4)
    assert asked and max(asked) <= 1e-3 - 1e-4 + 1e-12
    assert loop.report().missed == 0


def test_loop_state_record_round_trips_the_report() -> None:
    """fill() into a module-state record and LoopReport.from_state() give the loop's report."""
    t = FakeTime(start=0.0, overshoot_s=1e-4)
    loop = FixedRateLoop(60.0, 0.0, clock=t.clock, sleep=t.sleep)
    for k in range(50):
        loop.wait()
        t.work(0.03 if k == 20 else 0.001)
    state = np.zeros((), module_state_dtype("controller"))
    loop.fill(state)
    assert LoopReport.from_state(state) == loop.report()


def test_loop_rejects_non_positive_rates() -> None:
    """A rate must be finite and > 0, a last index ≥ 0, the spin shorter than a period."""
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(InvalidInputError, match="rate_hz"):
            FixedRateLoop(bad, 0.0)
    with pytest.raises(InvalidInputError, match="last_index"):
        FixedRateLoop(10.0, 0.0, last_index=-1)
    for spin in (-1e-4, 0.1, math.nan):
        with pytest.raises(InvalidInputError, match="spin_s"):
            FixedRateLoop(10.0, 0.0, spin_s=spin)


def test_histogram_bins_follow_the_edges() -> None:
    """Bin 0 is below 1 µs, bin i holds [edges[i−1], edges[i]), the last bin ≥ 1 s."""
    assert histogram_bin(0.0) == 0 and histogram_bin(9.99e-7) == 0
    for i, edge in enumerate(PERIOD_ERROR_EDGES_S):
        assert histogram_bin(float(edge)) == i + 1
        assert histogram_bin(float(edge) * (1 - 1e-9)) == i
    assert histogram_bin(5.0) == PERIOD_ERROR_BINS - 1


@settings(max_examples=60, deadline=None)
@given(
    values=st.lists(st.floats(1e-6, 0.9), min_size=1, max_size=400),
    q=st.sampled_from([0.5, 0.9, 0.99, 1.0]),
)
def test_histogram_quantile_bounds_the_exact_quantile_within_one_bin(
    values: list[float], q: float
) -> None:
    """Against numpy's exact (inverted-CDF) quantile v_q of the same values: the histogram's
    quantile is ≥ v_q and at most one bin width (a factor 10^(1/20)) above it."""
    counts = np.zeros(PERIOD_ERROR_BINS)
    for v in values:
        counts[histogram_bin(v)] += 1
    exact = float(np.quantile(np.array(values), q, method="inverted_cdf"))
    got = histogram_quantile(counts, q)
    assert exact <= got <= exact * 10 ** (1 / 20) * (1 + 1e-12)


def test_histogram_quantile_of_nothing_is_nan() -> None:
    """No samples: NaN, not a number pretending to be a measurement."""
    assert math.isnan(histogram_quantile(np.zeros(PERIOD_ERROR_BINS), 0.5))


# ----------------------------------------------------------------------------------------------
# layering


def test_importing_the_runtime_loads_no_experiment_code_and_its_modules_form_no_cycle() -> None:
    """`import selfmotion.runtime` in a fresh interpreter leaves `selfmotion.experiments` (the
    layer above: tables, figures, reports) unloaded; and the imports between the runtime's own
    modules (read from their source) form no cycle."""
    import ast
    import subprocess
    import sys
    from pathlib import Path

    code = "import selfmotion.runtime, sys; assert 'selfmotion.experiments' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)

    import selfmotion.runtime

    root = Path(selfmotion.runtime.__file__).parent
    names = {
        ".".join(f.relative_to(root).with_suffix("").parts).removesuffix(".__init__") or "": f
        for f in root.rglob("*.py")
    }
    edges: dict[str, set[str]] = {name: set() for name in names}
    for name, path in names.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level > 0:
                base = package.split(".") if package else []
                base = base[: len(base) - (node.level - 1)] if node.level > 1 else base
                target = ".".join([*base, *(node.module or "").split(".")]).strip(".")
                if target in names and target != name:
                    edges[name].add(target)
    state: dict[str, int] = {}

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for nxt in edges[node]:
            assert state.get(nxt) != 1, f"import cycle: {' -> '.join([*path, node, nxt])}"
            if nxt not in state:
                visit(nxt, [*path, node])
        state[node] = 2

    for node in edges:
        if node not in state:
            visit(node, [])
    assert "modules.arm" in edges and "process" in edges["modules.arm"]
