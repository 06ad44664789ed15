"""Start-up warm-up of the whole fast path: every kernel group, each called once.

This module sits at the top of the package: it imports the modules whose kernels it warms
(:mod:`.controller` for the step, :mod:`.batched`), never the other way round.  Each entry
point loads only its own group on first use (:func:`selfmotion.fast._numba.load_kernels`); call
:func:`warm_up` where one process uses both, or once after installing (``python -m
selfmotion.fast``) to fill numba's on-disk cache so that no later process compiles.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from ..kinematics import _compiled
from ._numba import BATCHED, GROUPS, STEP, group_load, load_kernels
from .batched import _exercise_batched
from .controller import _exercise_step

_EXERCISERS = {STEP: _exercise_step, BATCHED: _exercise_batched}


@dataclass(frozen=True)
class WarmUp:
    """How the fast path became ready: ``seconds`` [s] the first :func:`warm_up` took (import of
    numba, compilation or cache load of every group and of the compiled kinematics kernel, one
    call of each kernel), whether every kernel came from numba's on-disk cache, that cache's
    directory, and ``group_seconds`` [s] per group (compilation or cache load alone)."""

    seconds: float
    from_cache: bool
    cache_dir: str
    group_seconds: dict[str, float]


_lock = threading.Lock()
_warm: WarmUp | None = None


def warm_up() -> WarmUp:
    """Make every kernel ready (compile or load from the cache, then call each once).

    Call it at start-up, before a control loop: the first call costs the compilation (tens of
    seconds on a fresh machine) or the cache load (about a second); later calls return the
    first one's report at once.  The compiled single-configuration kinematics kernel
    (:mod:`selfmotion.kinematics._compiled`) is loaded too unless it is switched off.
    """
    global _warm
    with _lock:
        if _warm is not None:
            return _warm
        start = time.perf_counter()
        for group in GROUPS:
            load_kernels(group)
            _EXERCISERS[group]()
        compiled_fk = _compiled.kernel() is not None
        seconds = time.perf_counter() - start
        loads = [load for load in map(group_load, GROUPS) if load is not None]
        hits = sum(load.hits for load in loads)
        misses = sum(load.misses for load in loads)
        from_cache = misses == 0 and hits > 0
        if compiled_fk:
            from_cache = from_cache and not _compiled.status().compiled
        _warm = WarmUp(
            seconds=seconds,
            from_cache=from_cache,
            cache_dir=loads[0].cache_dir if loads else "",
            group_seconds={load.group: load.seconds for load in loads},
        )
        return _warm
