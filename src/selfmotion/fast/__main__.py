"""``python -m selfmotion.fast``: compile (or load) every kernel once and say how long it took.

Run it after installing the ``fast`` extra (or in a container image's build step) so that no
later process pays the compilation; numba keeps the result in its on-disk cache.
"""

from __future__ import annotations

from .warmup import warm_up


def main() -> None:
    """Warm up the fast path and print the report."""
    report = warm_up()
    how = "loaded from the cache" if report.from_cache else "compiled"
    groups = ", ".join(f"{name} {s:.1f} s" for name, s in report.group_seconds.items())
    print(f"selfmotion.fast: kernels {how} in {report.seconds:.1f} s ({groups})")
    print(f"numba cache: {report.cache_dir}")


if __name__ == "__main__":
    main()
