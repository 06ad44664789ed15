"""The ``selfmotion`` command.

```
selfmotion experiment 3 --out runs/e3        # one of the paper's experiments, lock-step
selfmotion experiment all --out runs         # all five, into runs/experiment1 … experiment5
selfmotion run my.toml --out runs/x          # any experiment file, lock-step
selfmotion run my.toml --out runs/x --processes   # ... as the multi-process system
selfmotion run my.toml --out runs/x --processes --transport zenoh   # ... its records over zenoh
selfmotion module arm my.toml --connect tcp/HOST:7447 --system-id ID  # one module, by hand
selfmotion report runs --out report.md       # our tables next to the paper's
selfmotion plan problems/panda__1cube.yaml --out runs/plan   # a TORM/CppFlow path problem
```

``--quick`` draws smaller figures; ``--no-figures`` draws none (no matplotlib needed);
``--gif`` also writes experiment 3's arm animation (opt-in: it costs more than the rest of the
run); ``--quiet`` hides the progress bar (shown on a terminal's stderr for lock-step runs that
take more than a few seconds).  Each run clears its folder's previous run first and streams its
samples to samples.csv; an interrupted run leaves them and a run.json with status
"interrupted".  Exit status: 0 on success, 1 when the package reports an error or a file
cannot be written (the message goes to stderr), 2 for bad command-line arguments (argparse),
130 when interrupted by SIGINT (Ctrl-C) and 143 by SIGTERM.
After each run the controller's final status is printed (``final status: reached (...)``); a
status other than "reached" also prints a one-line warning to stderr, but the exit status stays
0: the run itself succeeded.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from . import __version__
from .errors import SelfMotionError

if TYPE_CHECKING:
    from .experiments import RunResult
    from .experiments.overlay import ArmComparison
    from .runtime import RuntimeOptions


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="selfmotion",
        description="Reister's self-motion coordinates: run the paper's experiments and compare.",
    )
    parser.add_argument("--version", action="version", version=f"selfmotion {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    exp = sub.add_parser("experiment", help="run one of the paper's experiments (1-5) or all")
    exp.add_argument(
        "which", choices=["1", "2", "3", "4", "5", "all"], help="experiment number or 'all'"
    )
    exp.add_argument(
        "--out", required=True, type=Path, help="run folder (for 'all': the parent folder)"
    )
    _output_flags(exp)

    run = sub.add_parser("run", help="run an experiment file (TOML)")
    run.add_argument("file", type=Path, help="experiment file (schema: selfmotion.experiment_file)")
    run.add_argument("--out", required=True, type=Path, help="run folder")
    run.add_argument(
        "--processes", action="store_true", help="run the multi-process system, not lock-step"
    )
    run.add_argument(
        "--transport",
        choices=["shared_memory", "zenoh"],
        default="shared_memory",
        help="how the multi-process system's records travel (zenoh: extra 'zenoh')",
    )
    run.add_argument(
        "--listen",
        default=None,
        metavar="LOCATOR",
        help="zenoh: where the launcher listens (default tcp/127.0.0.1:0, a free port)",
    )
    run.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="LOCATOR",
        help="zenoh: a router to connect to (every session then talks through it)",
    )
    run.add_argument("--system-id", default="", help="zenoh: the run's system id")
    run.add_argument(
        "--remote",
        action="append",
        default=[],
        metavar="MODULE",
        help="zenoh: a module the launcher does not start (run it with 'selfmotion module')",
    )
    _output_flags(run)

    mod = sub.add_parser(
        "module", help="run one module of a zenoh multi-process system here (e.g. on another host)"
    )
    mod.add_argument("module", choices=["arm", "relay", "controller", "sequencer", "recorder"])
    mod.add_argument("file", type=Path, help="the experiment file the launcher runs")
    mod.add_argument(
        "--connect",
        action="append",
        required=True,
        metavar="LOCATOR",
        help="the launcher's (or a router's) locator, e.g. tcp/HOST:7447",
    )
    mod.add_argument("--system-id", required=True, help="the run's system id")
    mod.add_argument(
        "--mode",
        choices=["peer", "client"],
        default="peer",
        help="peer (meet the other modules directly) or client (through a router)",
    )
    mod.add_argument(
        "--listen",
        default="tcp/0.0.0.0:0",
        metavar="LOCATOR",
        help="peer mode: where this module listens for the others (default tcp/0.0.0.0:0)",
    )
    mod.add_argument("--out", type=Path, default=Path("."), help="folder for a recorder's files")
    mod.add_argument(
        "--arm", choices=["simulated", "mujoco"], default=None, help="the arm host interface"
    )

    sub.add_parser(
        "view",
        help="the browser view: replay a run folder, drive a robot, or watch a live run "
        "(extra 'viewer'; 'selfmotion view --help')",
        add_help=False,
    )
    rep = sub.add_parser("report", help="write the Markdown report comparing runs with the paper")
    rep.add_argument("runs", type=Path, help="folder holding run folders (or one run folder)")
    rep.add_argument("--out", required=True, type=Path, help="report file (Markdown)")
    rep.add_argument(
        "--no-baselines", action="store_true", help="skip the baseline comparison section"
    )
    plan = sub.add_parser(
        "plan", help="plan a TORM/CppFlow path problem (YAML): plan.csv, metrics.json, plan.png"
    )
    plan.add_argument("problem", type=Path, help="problem file (root/problems/NAME.yaml)")
    plan.add_argument("--out", required=True, type=Path, help="output folder")
    plan.add_argument(
        "--root", type=Path, default=None, help="benchmark folder (default: the file's grandparent)"
    )
    plan.add_argument("--no-figures", action="store_true", help="write no image")
    plan.add_argument(
        "--capsules",
        choices=["all", "jrl"],
        default="all",
        help="collision capsules checked: every file (all) or jrl's set (the Fetch without the "
        "head pan's)",
    )
    return parser


def _plan_command(args: argparse.Namespace) -> None:
    from .plan.run_folder import plan_problem

    run = plan_problem(
        args.problem,
        args.out,
        root=args.root,
        figures=not args.no_figures,
        capsule_set=args.capsules,
    )
    times = ", ".join(f"{k} {v:.2f} s" for k, v in run.plan.timings_s.items())
    valid = run.report is not None and run.report.valid
    print(
        f"{run.problem.name}: {run.problem.poses.shape[0]} waypoints, {run.problem.robot.n} "
        f"joints; valid (independent check): {valid}; planner stages: {times or 'none'}; "
        f"wrote {', '.join(f.name for f in run.files)} in {args.out}"
    )
    if not valid:
        why = "; ".join(run.report.failures) if run.report else "no joint path"
        print(f"selfmotion: warning: {run.problem.name}: plan not valid ({why})", file=sys.stderr)


def _output_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true", help="smaller figures")
    parser.add_argument("--no-figures", action="store_true", help="write no images")
    parser.add_argument(
        "--gif", action="store_true", help="also write experiment 3's arm animation (slow)"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument(
        "--arm",
        choices=["simulated", "mujoco", "both"],
        default=None,
        help="the arm host interface (default: the file's arm_backend, else simulated; "
        "mujoco: the physics arm, extra 'mujoco'; both: a lock-step run on each, into "
        "OUT/simulated and OUT/mujoco, and figures overlaying them in OUT)",
    )


def _terminate(signum: int, frame: object) -> None:
    from .experiments.run_folder import Interrupted

    raise Interrupted(signum)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line ``argv`` (default: ``sys.argv[1:]``); return the exit status."""
    words = list(sys.argv[1:] if argv is None else argv)
    if words[:1] == ["view"]:
        from .viewer.cli import main as view_main

        return view_main(words[1:])
    args = _parser().parse_args(words)
    main_thread = threading.current_thread() is threading.main_thread()
    # SIGTERM ends a run as Ctrl-C does: run.json says "interrupted" and the exit status is 143.
    previous = signal.signal(signal.SIGTERM, _terminate) if main_thread else None
    try:
        return _command(args)
    finally:
        if main_thread and previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _command(args: argparse.Namespace) -> int:
    from . import experiments

    try:
        if args.command == "plan":
            _plan_command(args)
            return 0
        if args.command in ("experiment", "run"):
            output = {
                "quick": args.quick,
                "figures": not args.no_figures,
                "gif": args.gif,
            }
        if args.command in ("experiment", "run") and args.arm == "both":
            if args.command == "run" and args.processes:
                raise SelfMotionError("--arm both runs lock-step (drop --processes)")
            which = [args.file] if args.command == "run" else None
            if which is None:
                which = list(range(1, 6)) if args.which == "all" else [int(args.which)]
            for k in which:
                out = (
                    args.out / f"experiment{k}"
                    if args.command == "experiment" and (args.which == "all")
                    else args.out
                )
                _print_comparison(
                    experiments.compare_arms(
                        k,
                        out,
                        quick=args.quick,
                        figures=not args.no_figures,
                        progress=False if args.quiet else None,
                    )
                )
        elif args.command == "experiment":
            numbers = range(1, 6) if args.which == "all" else [int(args.which)]
            for k in numbers:
                out = args.out / f"experiment{k}" if args.which == "all" else args.out
                result = experiments.run(
                    k, out, progress=False if args.quiet else None, arm_backend=args.arm, **output
                )
                _print_run(result)
        elif args.command == "run":
            if args.processes:
                result = experiments.run_multiprocess(
                    args.file,
                    args.out,
                    arm_backend=args.arm,
                    options=_runtime_options(args),
                    **output,
                )
            else:
                result = experiments.run(
                    args.file,
                    args.out,
                    progress=False if args.quiet else None,
                    arm_backend=args.arm,
                    **output,
                )
            _print_run(result)
        elif args.command == "module":
            return _module(args)
        else:
            report = experiments.write_report(args.runs, args.out, baselines=not args.no_baselines)
            done = sum(s.run_dir is not None for s in report.sections)
            print(f"wrote {args.out} ({done} of 5 experiments)")
    except KeyboardInterrupt as exc:
        from .experiments.run_folder import Interrupted, signal_of

        signum = signal_of(exc)
        where = exc.out_dir if isinstance(exc, Interrupted) else None
        kept = f"; samples so far and run.json (status interrupted) in {where}" if where else ""
        print(f"selfmotion: interrupted by {signal.Signals(signum).name}{kept}", file=sys.stderr)
        return 128 + signum
    except SelfMotionError as exc:
        print(f"selfmotion: error: {exc}", file=sys.stderr)
        return 1
    except BrokenPipeError:
        # The reader of our output went away (`selfmotion ... | head`): the run itself is done.
        sys.stderr.close()
        return 0
    except OSError as exc:  # e.g. --out under a regular file, a full disk, no permission
        print(f"selfmotion: error: {exc}", file=sys.stderr)
        return 1
    return 0


def _print_comparison(comparison: ArmComparison) -> None:
    for arm, result in comparison.runs.items():
        drift = comparison.drift[arm]
        print(
            f"{result.spec.name} on {arm}: {final_status(result)[0]}, hand drift "
            f"{drift.position_m * 1e3:.3f} mm / {drift.orientation_rad * 1e3:.3f} mrad, joints "
            f"back to {result.joint_return_error:.1e} rad; wrote {result.out_dir}"
        )
    print("overlay: " + ", ".join(str(f) for f in comparison.files))


def _runtime_options(args: argparse.Namespace) -> RuntimeOptions:
    from .runtime import RuntimeOptions

    fields: dict[str, Any] = {"transport": args.transport, "system_id": args.system_id}
    if args.listen is not None:
        fields["zenoh_listen"] = args.listen
    if args.connect:
        fields["zenoh_connect"] = tuple(args.connect)
        fields["zenoh_mode"] = "client"
    if args.remote:
        fields["remote_modules"] = tuple(args.remote)
    return RuntimeOptions(**fields)


def _module(args: argparse.Namespace) -> int:
    import dataclasses

    from .experiment_file import load_experiment
    from .runtime import RuntimeOptions
    from .runtime.remote import run_module_here

    spec = load_experiment(args.file)
    if args.arm is not None:
        spec = dataclasses.replace(spec, arm_backend=args.arm)
    options = RuntimeOptions(
        transport="zenoh",
        zenoh_mode=args.mode,
        zenoh_connect=tuple(args.connect),
        zenoh_listen=args.listen,
        system_id=args.system_id,
    )
    run_module_here(spec, args.module, options, args.out)
    print(f"{args.module}: finished")
    return 0


def final_status(result: RunResult) -> tuple[str, str]:
    """The controller's status at the end of a run and its detail.

    Lock-step runs carry the controller's last report; for a multi-process run it is decoded
    from the ``status`` column of the last recorded sample (no detail is recorded there).
    """
    if result.lockstep is not None:
        info = result.lockstep.info
        return str(info.status), str(info.detail) or "no detail"
    from .control.codes import StatusCode

    code = round(float(result.samples["status"][-1]))
    name = StatusCode(code).label if code in set(StatusCode) else f"code {code}"
    return name, "last recorded sample"


def _print_run(result: RunResult) -> None:
    t = result.timings_s
    print(
        f"{result.spec.name}: {len(result.samples)} samples, {len(result.files)} files in "
        f"{result.out_dir} ({result.mode}, {t['total']:.2f} s); joints end "
        f"{result.joint_return_error:.2e} rad from the start"
    )
    status, detail = final_status(result)
    print(f"final status: {status} ({detail})")
    if status != "reached":
        print(
            f"selfmotion: warning: {result.spec.name} ended with status {status!r}, "
            f"not 'reached' ({detail})",
            file=sys.stderr,
        )
    for table in result.tables:
        print()
        print(table.to_markdown())


if __name__ == "__main__":
    sys.exit(main())
