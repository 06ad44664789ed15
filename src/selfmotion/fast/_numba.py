"""Lazy loading of numba and of the compiled kernels, one group of entry points at a time.

numba is an optional dependency (the ``fast`` extra).  ``import selfmotion.fast`` works without
it; the first use of a fast API loads it here and raises :class:`FastPathUnavailableError`
naming the extra when it is missing.

**Groups and lazy compilation.**  The entry points of :mod:`selfmotion.fast._kernels` carry
explicit signatures but are not compiled at import: :func:`load_kernels` compiles (or loads
from numba's on-disk cache) the entries of one group — :data:`STEP` (the controller step:
``step_kernel``, ``finish_kernel``, ``singular_values_kernel``) or :data:`BATCHED` (the batched
self-motion facts) — and then disables their compilation: a call with
other argument types raises instead of compiling inside a control loop.  A controller process
so compiles and maps only the step kernels, a planner only the batched ones.
:func:`selfmotion.fast.warm_up` loads every group (and the compiled kinematics kernel).

**The cache.**  numba writes its cache next to the source (``selfmotion/fast/__pycache__``);
where that directory is read-only (a system site-packages) it falls back to the user's cache
directory (``$XDG_CACHE_HOME/numba`` or ``~/.cache/numba``).  Set ``NUMBA_CACHE_DIR`` before
Python starts to choose another writable place.
"""

from __future__ import annotations

import importlib
import threading
import time
from dataclasses import dataclass
from types import ModuleType

from ..errors import FastPathUnavailableError, InvalidInputError

#: The pip extra that installs numba.
EXTRA = "fast"
#: The oldest numba the kernels are tested with.
MIN_NUMBA = (0, 60)
#: The controller step's kernels.
STEP = "step"
#: The batched kernels (``selfmotion.fast.batched``).
BATCHED = "batched"
#: Every group, in the order :func:`selfmotion.fast.warm_up` loads them.
GROUPS = (STEP, BATCHED)


@dataclass(frozen=True)
class GroupLoad:
    """How one group became ready: ``seconds`` [s] its compilation or cache load took (not the
    import of numba), numba's cache ``hits`` and ``misses`` over its entries, the cache
    directory."""

    group: str
    seconds: float
    hits: int
    misses: int
    cache_dir: str


_lock = threading.Lock()
_module: ModuleType | None = None
_loads: dict[str, GroupLoad] = {}


def _numba_version(numba: ModuleType) -> tuple[int, ...]:
    parts = []
    for part in str(numba.__version__).split(".")[:2]:
        digits = "".join(ch for ch in part if ch.isdigit())
        parts.append(int(digits) if digits else 0)
    return tuple(parts)


def _kernels_module() -> ModuleType:
    global _module
    if _module is None:
        try:
            numba = importlib.import_module("numba")
        except ImportError as exc:
            raise FastPathUnavailableError(
                "selfmotion.fast needs numba, which is not installed: "
                f"pip install 'selfmotion[{EXTRA}]' (numba>={MIN_NUMBA[0]}.{MIN_NUMBA[1]})"
            ) from exc
        if _numba_version(numba) < MIN_NUMBA:
            raise FastPathUnavailableError(
                f"selfmotion.fast needs numba>={MIN_NUMBA[0]}.{MIN_NUMBA[1]}, found "
                f"{numba.__version__}: pip install -U 'selfmotion[{EXTRA}]'"
            )
        _module = importlib.import_module("selfmotion.fast._kernels")
    return _module


def load_kernels(group: str = STEP) -> ModuleType:
    """The kernels module with the entries of ``group`` compiled or loaded from the cache
    (importing numba on first use); other groups stay uncompiled until asked for."""
    if group in _loads and _module is not None:
        return _module
    if group not in GROUPS:
        raise InvalidInputError(f"unknown kernel group {group!r}; groups are {GROUPS}")
    with _lock:
        module = _kernels_module()
        if group not in _loads:
            start = time.perf_counter()
            hits = misses = 0
            cache_dir = ""
            for name, (entry_group, signature) in module.ENTRIES.items():
                if entry_group != group:
                    continue
                dispatcher = getattr(module, name)
                dispatcher.compile(signature)
                dispatcher.disable_compile()
                stats = dispatcher.stats
                hits += sum(stats.cache_hits.values())
                misses += sum(stats.cache_misses.values())
                cache_dir = str(stats.cache_path)
            seconds = time.perf_counter() - start
            _loads[group] = GroupLoad(group, seconds, hits, misses, cache_dir)
    return module


def group_load(group: str) -> GroupLoad | None:
    """The :class:`GroupLoad` of ``group`` if it has been loaded in this process, else None."""
    return _loads.get(group)
