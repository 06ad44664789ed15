"""Benchmark: FK + spatial Jacobian of the Panda, single and batched, next to Pinocchio.

Run ``python benchmarks/bench_kinematics.py [--batch 10000] [--calls 3000]``.  Prints a table of
median times: one ``Chain.fk_and_jacobian`` / ``fk`` call on the NumPy reference
(``backend="numpy"``) and on the compiled single-configuration kernel (``backend="auto"``, when
numba is installed), the batched call on N configurations, the compiled ``selfmotion.fast``
J + null vector (single and batched, when the ``fast`` extra is installed; it computes more than
FK + J), and — when Pinocchio is installed — its forward kinematics + WORLD frame Jacobian of
panda_link8 on the same URDF (``tests/data/panda_arm.urdf``), with the ratios.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

import selfmotion as sm
from _peers import pinocchio_panda  # benchmarks/_peers.py


def median_seconds_per_call(call: Callable[[], Any], calls: int, blocks: int = 15) -> float:
    """Median over ``blocks`` of the mean time of ``calls // blocks`` back-to-back calls [s]."""
    per_block = max(1, calls // blocks)
    for _ in range(min(per_block, 50)):  # warm-up
        call()
    times = []
    for _ in range(blocks):
        start = time.perf_counter()
        for _ in range(per_block):
            call()
        times.append((time.perf_counter() - start) / per_block)
    return statistics.median(times)


def pinocchio_fk_and_jacobian() -> tuple[str, Callable[[np.ndarray], Any]] | None:
    """Pinocchio's FK + WORLD frame Jacobian of the flange as one callable, or None if absent."""
    peer = pinocchio_panda()
    if peer is None:
        return None
    pin, model, data, frame = peer
    world = pin.ReferenceFrame.WORLD

    def fk_and_jacobian(theta: np.ndarray) -> tuple[Any, np.ndarray]:
        pin.computeJointJacobians(model, data, theta)  # also runs forward kinematics
        T = pin.updateFramePlacement(model, data, frame)
        return T, pin.getFrameJacobian(model, data, frame, world)

    return str(pin.__version__), fk_and_jacobian


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--batch", type=int, default=10_000, help="N configurations for the batched call"
    )
    parser.add_argument("--calls", type=int, default=3_000, help="single calls timed per method")
    args = parser.parse_args()

    panda = sm.models.panda()
    rng = np.random.default_rng(0)
    theta = panda.random_configurations(1, rng)[0]
    batch = panda.random_configurations(args.batch, rng)

    rows: list[tuple[str, float, float]] = []  # (what, µs per configuration, configurations/s)

    single = median_seconds_per_call(lambda: panda.fk_and_jacobian(theta, "numpy"), args.calls)
    rows.append(("selfmotion  fk_and_jacobian, single, numpy", single * 1e6, 1.0 / single))
    fk_only = median_seconds_per_call(lambda: panda.fk(theta, "numpy"), args.calls)
    rows.append(("selfmotion  fk, single, numpy", fk_only * 1e6, 1.0 / fk_only))
    try:
        sm.kinematics.load_compiled()
        compiled = True
    except sm.FastPathUnavailableError:
        compiled = False
    if compiled:
        for label, call in (
            ("fk_and_jacobian", lambda: panda.fk_and_jacobian(theta)),
            ("fk", lambda: panda.fk(theta)),
        ):
            t = median_seconds_per_call(call, args.calls)
            rows.append((f"selfmotion  {label}, single, compiled (auto)", t * 1e6, 1.0 / t))
    batched = median_seconds_per_call(lambda: panda.fk_and_jacobian(batch), 7, blocks=7)
    rows.append(
        (
            f"selfmotion  fk_and_jacobian, batch N={args.batch}",
            batched / args.batch * 1e6,
            args.batch / batched,
        )
    )

    try:
        from selfmotion import fast
    except ImportError:
        fast = None  # type: ignore[assignment]
    if fast is not None:
        try:
            fast.warm_up()
        except sm.FastPathUnavailableError:
            fast = None  # type: ignore[assignment]
    if fast is not None:
        one = theta[None]
        f_single = median_seconds_per_call(
            lambda: fast.jacobians_and_null_vectors(panda, one, threads=1), args.calls
        )
        rows.append(
            ("selfmotion.fast  J + null vector, single (N=1)", f_single * 1e6, 1 / f_single)
        )
        for threads in (1, 2):
            f_batch = median_seconds_per_call(
                lambda t=threads: fast.jacobians_and_null_vectors(panda, batch, threads=t),
                15,
                blocks=15,
            )
            rows.append(
                (
                    f"selfmotion.fast  J + null vector, batch N={args.batch}, {threads} thread(s)",
                    f_batch / args.batch * 1e6,
                    args.batch / f_batch,
                )
            )

    pin_version = None
    pin_single = None
    peer = pinocchio_fk_and_jacobian()
    if peer is not None:
        pin_version, pin_call = peer
        pin_single = median_seconds_per_call(lambda: pin_call(theta), args.calls)
        rows.append(("pinocchio   fk + WORLD frame J, single", pin_single * 1e6, 1.0 / pin_single))
        pin_loop = median_seconds_per_call(lambda: [pin_call(t) for t in batch], 3, blocks=3)
        rows.append(
            (
                f"pinocchio   fk + J, Python loop N={args.batch}",
                pin_loop / args.batch * 1e6,
                args.batch / pin_loop,
            )
        )

    print(
        f"Panda (n = {panda.n}) FK + spatial Jacobian  —  Python {platform.python_version()}, "
        f"NumPy {np.__version__}, Pinocchio {pin_version or 'not installed'}"
    )
    width = max(len(r[0]) for r in rows)
    ratio_head = "  time / pinocchio single" if pin_single is not None else ""
    print(f"{'method':<{width}}  {'µs / config':>12}  {'configs / s':>13}{ratio_head}")
    print(f"{'-' * width}  {'-' * 12}  {'-' * 13}" + ("  " + "-" * 24 if pin_single else ""))
    for what, us, rate in rows:
        ratio = f"  {us * 1e-6 / pin_single:>23.2f}×" if pin_single is not None else ""
        print(f"{what:<{width}}  {us:>12.2f}  {rate:>13,.0f}{ratio}")
    print(
        f"\nbatched (N={args.batch}) vs single calls: "
        f"{single / (batched / args.batch):.1f}× the throughput"
    )


if __name__ == "__main__":
    main()
