"""``selfmotion view``: the browser view from the command line.

```
python -m selfmotion.viewer runs/e3                 # replay a run folder
python -m selfmotion.viewer --robot panda           # drive the controller (a models name)
python -m selfmotion.viewer --urdf arm.urdf         # drive a URDF robot, drawn with its meshes
python -m selfmotion.viewer --urdf arm.urdf --base link0 --tip link7
python -m selfmotion.viewer --live 3 --out runs/l3   # run an experiment as the multi-process
                                                    # system and watch it live
python -m selfmotion.viewer runs/e3 --port 0        # a free port; --host to listen elsewhere
python -m selfmotion.viewer runs/e3 --scene obstacles.toml   # with boxes, spheres, capsules
python -m selfmotion.viewer --urdf panda.urdf --plan runs/plan  # a plan's hand path
```

``--urdf`` without ``--base``/``--tip`` takes the URDF's root link and walks down to where
the serial chain branches or meets a gripper joint
(:func:`~selfmotion.viewer.urdf_visual.chain_ends`); the URDF's ``<visual>`` meshes are
drawn where they load, cylinders elsewhere (a warning names the mesh files that did not).

``--scene FILE`` draws obstacles (boxes, spheres, capsules) from a TOML or JSON file in any
mode; the format is in :mod:`selfmotion.viewer.scene_file`.  ``--plan PATH`` draws the hand
path of a ``plan.csv`` (:mod:`selfmotion.viewer.plan_file`; its joint columns named as the
robot's joints); the interactive arm starts at its first waypoint unless ``--theta0`` says.

The URL is printed as soon as the server listens.  The server runs until Ctrl-C (closing
the browser tab does not stop it; a live run's page stays up after the run ends, showing its
last state).  Exit status: 130 after Ctrl-C, 1 when the package reports
an error (the port is taken, the folder is not a run, ...; the message goes to stderr), 2 for
bad arguments (argparse).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .. import models
from ..errors import SelfMotionError
from .errors import ViewerError, ViewerWarning

if TYPE_CHECKING:
    from .interactive import InteractiveServer
    from .live import LiveServer
    from .replay import ReplayServer

#: The exit status after Ctrl-C (128 + SIGINT), as shells report it.
EXIT_INTERRUPTED = 130


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="selfmotion view",
        description="The browser view: replay a run folder, or drive a robot interactively.",
    )
    parser.add_argument(
        "run_dir", nargs="?", type=Path, help="a run folder (samples.csv, run.json)"
    )
    parser.add_argument(
        "--robot", choices=list(models.__all__), help="interactive: drive this built-in robot"
    )
    parser.add_argument(
        "--urdf", type=Path, metavar="PATH", help="interactive: drive the robot of this URDF"
    )
    parser.add_argument("--base", metavar="LINK", help="--urdf: the chain's base link (root)")
    parser.add_argument(
        "--tip", metavar="LINK", help="--urdf: the chain's tip link (where the chain branches)"
    )
    parser.add_argument(
        "--theta0", type=float, nargs="+", metavar="RAD", help="interactive: start joints [rad]"
    )
    parser.add_argument(
        "--live",
        metavar="EXPERIMENT",
        help="run an experiment (1-5 or a TOML file) as the multi-process system, shown live",
    )
    parser.add_argument("--out", type=Path, help="--live: the run folder (samples.csv, ...)")
    parser.add_argument(
        "--scene",
        type=Path,
        metavar="FILE",
        help="obstacles to draw: a TOML or JSON file of box, sphere, capsule entries [m, rad]",
    )
    parser.add_argument(
        "--plan",
        type=Path,
        metavar="PATH",
        help="a planned path to draw: plan.csv (or its folder) of 'selfmotion plan --out'",
    )
    parser.add_argument("--host", default="127.0.0.1", help="address to listen on (127.0.0.1)")
    parser.add_argument("--port", type=int, default=8080, help="port (8080; 0: any free port)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the view for ``argv`` (default ``sys.argv[1:]``) until Ctrl-C; the exit status."""
    parser = _parser()
    args = parser.parse_args(argv)
    sources = (args.run_dir, args.robot, args.urdf, args.live)
    if sum(source is not None for source in sources) != 1:
        parser.error("give one of: a run folder, --robot NAME, --urdf PATH, --live EXPERIMENT")
    if (args.live is None) != (args.out is None):
        parser.error("--live EXPERIMENT goes with --out DIR")
    if args.theta0 is not None and args.robot is None and args.urdf is None:
        parser.error("--theta0 goes with --robot or --urdf")
    if (args.base is not None or args.tip is not None) and args.urdf is None:
        parser.error("--base and --tip go with --urdf")
    if args.plan is not None and args.live is not None:
        parser.error("--plan goes with a run folder, --robot or --urdf")
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", ViewerWarning)
            server = _start(args)
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    except SelfMotionError as exc:
        print(f"selfmotion view: error: {exc}", file=sys.stderr)
        return 1
    for warning in caught:  # what the view draws less of (meshes that did not load, ...)
        if issubclass(warning.category, ViewerWarning):
            print(f"selfmotion view: warning: {warning.message}", file=sys.stderr)
        else:
            warnings.showwarning(
                warning.message, warning.category, warning.filename, warning.lineno
            )
    try:
        print(f"selfmotion view: {server.url}  (Ctrl-C to stop)", flush=True)
        if args.live is not None:
            from .live import LiveServer, run_live

            assert isinstance(server, LiveServer)
            outcome = run_live(server.spec, args.out, server)
            if outcome.exit_code >= 128:  # the launcher stopped the system on a signal
                print(f"selfmotion view: stopped ({outcome.reason})", flush=True)
                return outcome.exit_code
            where = sys.stdout if outcome.ok else sys.stderr
            print(f"selfmotion view: the run ended: {outcome.reason}", file=where, flush=True)
        threading.Event().wait()
    except KeyboardInterrupt:
        print("selfmotion view: stopped", flush=True)
        return EXIT_INTERRUPTED
    finally:
        server.close()
    return 0


def _start(args: argparse.Namespace) -> ReplayServer | InteractiveServer | LiveServer:
    from .plan_file import read_plan_joints

    obstacles = None
    if args.scene is not None:
        from .scene_file import load_scene_file

        obstacles = load_scene_file(args.scene)
    if args.live is not None:
        from ..experiment_file import load_experiment
        from .live import LiveServer

        spec = load_experiment(args.live)
        return LiveServer(spec, host=args.host, port=args.port, obstacles=obstacles)
    if args.run_dir is not None:
        from .replay import ReplayServer
        from .run_folder import load_run

        run = load_run(args.run_dir)
        path = None if args.plan is None else read_plan_joints(args.plan, run.robot)
        return ReplayServer(
            run,
            host=args.host,
            port=args.port,
            obstacles=obstacles,
            path=None if path is None else run.robot.fk(path, backend="numpy"),
        )
    from .interactive import InteractiveServer

    if args.urdf is not None:
        from ..kinematics import Chain
        from .urdf_visual import chain_ends

        base, tip = chain_ends(args.urdf, args.base, args.tip)
        robot = Chain.from_urdf(args.urdf, base, tip)
    else:
        robot = getattr(models, args.robot)()
    theta0 = None if args.theta0 is None else np.array(args.theta0)
    if theta0 is not None and theta0.shape != (robot.n,):
        raise ViewerError(f"--theta0: {robot.name} has {robot.n} joints, got {theta0.size} values")
    plan = None if args.plan is None else read_plan_joints(args.plan, robot)
    if plan is not None and theta0 is None:
        theta0 = plan[0]  # the arm starts where the plan does
    return InteractiveServer(
        robot,
        theta0,
        host=args.host,
        port=args.port,
        urdf=args.urdf,
        obstacles=obstacles,
        path=None if plan is None else robot.fk(plan, backend="numpy"),
    )
