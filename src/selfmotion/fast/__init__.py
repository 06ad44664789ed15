"""The fast path: the controller step as one compiled kernel, and batched self-motion facts.

Needs numba (``pip install 'selfmotion[fast]'``); this package imports without it and raises
:class:`FastPathUnavailableError` on first use.  See :mod:`selfmotion.fast.controller` for the
step (and its switch rule to the reference), :mod:`selfmotion.fast.batched` for the batched
API, :mod:`selfmotion.fast._numba` for compilation (lazily, one group of kernels per entry
point) and the on-disk cache, and :mod:`selfmotion.fast.warmup` for :func:`warm_up` (also
``python -m selfmotion.fast``, to fill the cache once after installing).
"""

from ..errors import FastPathUnavailableError
from .batched import (
    NullVectors,
    SelfMotionSamples,
    jacobians_and_null_vectors,
    null_spaces,
    self_motion_samples,
)
from .controller import (
    MODE_NAMES,
    PATH_LIMITS,
    PATH_QR,
    PATH_REFERENCE,
    PATH_SVD,
    STATUS_NAMES,
    FastController,
    StepArrays,
)
from .model import FAST_PATH_MIN_RATIO
from .warmup import WarmUp, warm_up

__all__ = [
    "FAST_PATH_MIN_RATIO",
    "MODE_NAMES",
    "PATH_LIMITS",
    "PATH_QR",
    "PATH_REFERENCE",
    "PATH_SVD",
    "STATUS_NAMES",
    "FastController",
    "FastPathUnavailableError",
    "NullVectors",
    "SelfMotionSamples",
    "StepArrays",
    "WarmUp",
    "jacobians_and_null_vectors",
    "null_spaces",
    "self_motion_samples",
    "warm_up",
]
