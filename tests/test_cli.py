"""The ``selfmotion`` command: experiment, run (lock-step or --processes) and report.

The multi-process run is replaced by a recording stand-in: the real system has its own tests
(tests/test_runtime_system.py).  Here we only check that --processes hands the parsed spec
and the folder to ``selfmotion.runtime.run_processes`` and builds the folder from its samples.

Run time: about 5 s.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import selfmotion
from selfmotion import cli, experiments, runtime
from selfmotion.experiment_file import ExperimentSpec, builtin_path
from selfmotion.lockstep import run_lockstep
from selfmotion.recording import Samples


def test_experiment_command_writes_a_run_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`selfmotion experiment 1 --out DIR --quick` exits 0.  It writes samples, Table 1, Figs. 5–6
    and run.json, and prints how far the joints end from their start."""
    assert cli.main(["experiment", "1", "--out", str(tmp_path), "--quick"]) == 0
    for name in (
        "samples.csv",
        "table1.md",
        "table1.csv",
        "fig05_x5.png",
        "fig06_x6.png",
        "run.json",
    ):
        assert (tmp_path / name).is_file(), name
    out = capsys.readouterr().out
    assert "experiment1" in out and "from the start" in out


@pytest.mark.slow
def test_experiment_all_writes_five_folders(tmp_path: Path) -> None:
    """`selfmotion experiment all` runs the five experiments into DIR/experiment1 … 5."""
    assert cli.main(["experiment", "all", "--out", str(tmp_path), "--no-figures"]) == 0
    for k in range(1, 6):
        doc = json.loads((tmp_path / f"experiment{k}" / "run.json").read_text())
        assert doc["experiment"] == f"experiment{k}"
        assert not list((tmp_path / f"experiment{k}").glob("*.png"))


def test_run_command_takes_a_toml_file(tmp_path: Path) -> None:
    """`selfmotion run FILE.toml --out DIR` runs the file lock-step."""
    toml = tmp_path / "e.toml"
    toml.write_text(builtin_path("experiment3").read_text())
    assert cli.main(["run", str(toml), "--out", str(tmp_path / "out"), "--no-figures"]) == 0
    doc = json.loads((tmp_path / "out" / "run.json").read_text())
    assert doc["mode"] == "lockstep" and doc["source"] == str(toml)


def test_missing_file_exits_1_with_a_message(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A missing experiment file is exit status 1, with the error on stderr."""
    assert cli.main(["run", str(tmp_path / "nope.toml"), "--out", str(tmp_path)]) == 1
    assert "no experiment file" in capsys.readouterr().err


_PLANAR = """
name = "planar"
robot = "planar3r"
theta0 = [0.3, 0.9, 0.9]
duration_s = 1.0
[[goals]]
t = 0.0
dx = [0.0, DX, 0.0]
"""


def test_out_under_a_regular_file_exits_1_with_a_message(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--out below a regular file (an OSError) is exit status 1 with `selfmotion: error:`."""
    toml = tmp_path / "e.toml"
    toml.write_text(_PLANAR.replace("DX", "0.01"))
    out = toml / "run"
    assert cli.main(["run", str(toml), "--out", str(out), "--no-figures"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("selfmotion: error: ") and str(out) in err


@pytest.mark.parametrize(("dx", "status"), [("0.01", "reached"), ("10.0", "singular")])
def test_run_prints_the_final_status_and_warns_unless_reached(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], dx: str, status: str
) -> None:
    """After a run the final status is printed as `final status: <status> (<detail>)`, equal to
    run.json's; a status other than "reached" adds one warning line on stderr, exit status 0."""
    toml = tmp_path / "e.toml"
    toml.write_text(_PLANAR.replace("DX", dx))
    assert cli.main(["run", str(toml), "--out", str(tmp_path / "out"), "--no-figures"]) == 0
    doc = json.loads((tmp_path / "out" / "run.json").read_text())
    captured = capsys.readouterr()
    assert doc["result"]["final_status"] == status
    line = f"final status: {status} ({doc['result']['final_detail']})"
    assert line in captured.out.splitlines()
    warnings = [ln for ln in captured.err.splitlines() if "warning" in ln]
    assert len(warnings) == (0 if status == "reached" else 1)
    if warnings:
        assert status in warnings[0]


def test_bad_experiment_number_is_a_usage_error() -> None:
    """`selfmotion experiment 9` is rejected by the argument parser (exit status 2)."""
    with pytest.raises(SystemExit) as exc:
        cli.main(["experiment", "9", "--out", "x"])
    assert exc.value.code == 2


@dataclass
class _Outcome:
    """The parts of selfmotion.runtime.RunOutcome that the run folder uses."""

    samples_path: Path
    joints_path: Path
    ok: bool = True
    reason: str = ""

    def to_json_dict(self) -> dict[str, Any]:
        return {"exit_code": 0, "samples_path": str(self.samples_path)}


def test_processes_flag_runs_the_multiprocess_launcher(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """--processes calls runtime.run_processes(spec, out_dir).  The tables are then built from the
    samples.csv it wrote, and run.json records mode "processes" and the launcher's report."""
    calls: list[tuple[ExperimentSpec, Path]] = []

    def fake_run_processes(spec: ExperimentSpec, out_dir: Path, options: object) -> _Outcome:
        calls.append((spec, Path(out_dir)))
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        result = run_lockstep(
            spec.robot,
            spec.theta0,
            spec.schedule,
            spec.duration_s,
            spec.controller_options,
            spec.arm_options,
        )
        result.samples.write_csv(out / "samples.csv")
        return _Outcome(out / "samples.csv", out / "joints.csv")

    monkeypatch.setattr(runtime, "run_processes", fake_run_processes)
    toml = builtin_path("experiment1")
    assert cli.main(["run", str(toml), "--out", str(tmp_path), "--processes", "--no-figures"]) == 0
    assert len(calls) == 1 and calls[0][0].name == "experiment1" and calls[0][1] == tmp_path
    doc = json.loads((tmp_path / "run.json").read_text())
    assert doc["mode"] == "processes" and doc["result"]["launcher"]["exit_code"] == 0
    table = experiments.RunTable.read_csv(tmp_path / "table1.csv", 1)
    assert table.value(1, "x5") == pytest.approx(0.75, abs=1e-4)


def test_report_command_writes_markdown(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`selfmotion report RUNS --out report.md` works on a folder holding one quick run: the
    report has experiment 3's section, and the others say they were not run."""
    assert cli.main(["experiment", "3", "--out", str(tmp_path / "e3"), "--no-figures"]) == 0
    report = tmp_path / "report.md"
    assert cli.main(["report", str(tmp_path), "--out", str(report), "--no-baselines"]) == 0
    text = report.read_text()
    assert text.startswith("# ") and "**Table 3.**" in text
    assert text.count("No run folder of this experiment") == 4
    assert "1 of 5 experiments" in capsys.readouterr().out


def test_report_on_a_folder_without_runs_exits_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A report on a folder without run folders is exit status 1 with a message."""
    assert cli.main(["report", str(tmp_path), "--out", str(tmp_path / "r.md")]) == 1
    assert "no run folders" in capsys.readouterr().err


def test_console_entry_point_runs() -> None:
    """`python -m selfmotion.cli --version` prints the package version (the selfmotion script's
    entry point is selfmotion.cli:main)."""
    done = subprocess.run(
        [sys.executable, "-m", "selfmotion.cli", "--version"],
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
    )
    assert done.stdout.strip() == f"selfmotion {selfmotion.__version__}"


def _long_experiment(tmp_path: Path) -> Path:
    """Experiment 3's file run for 600 s simulated (minutes of wall time): long enough to be
    interrupted while it runs."""
    text = builtin_path("experiment3").read_text()
    path = tmp_path / "long.toml"
    path.write_text(text.replace("duration_s = 7.95", "duration_s = 600.0"))
    return path


def _rows(path: Path) -> int:
    if not path.is_file():
        return 0
    return max(len(path.read_text().splitlines()) - 1, 0)


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupted_lockstep_run_keeps_its_samples_and_says_so(
    tmp_path: Path, signum: int, code: int
) -> None:
    """A `selfmotion run` subprocess sent SIGINT / SIGTERM once samples.csv has rows exits
    130 / 143.  It leaves a parseable samples.csv (every row up to the interrupt, 20 Hz from
    t = 0) and a run.json with status "interrupted" naming the signal, and none of the previous
    run's files that this run did not write."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "table3.md").write_text("an old table\n")
    (out / "notes.txt").write_text("the user's own file\n")
    (out / "run.json").write_text(json.dumps({"experiment": "old", "files": ["table3.md"]}))
    env = {**os.environ, "PYTHONPATH": str(Path(selfmotion.__file__).parents[1])}
    flags = ["--out", str(out), "--no-figures"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "selfmotion.cli", "run", str(_long_experiment(tmp_path)), *flags],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        # A child of a non-interactive shell may inherit SIGINT ignored; restore the default so
        # Python installs its KeyboardInterrupt handler.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        deadline = time.monotonic() + 60.0
        while _rows(out / "samples.csv") < 3:
            assert proc.poll() is None, proc.communicate()[1]
            assert time.monotonic() < deadline, "no samples within 60 s"
            time.sleep(0.05)
        seen = _rows(out / "samples.csv")
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=60.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == code, err
    assert "Traceback" not in err and signal.Signals(signum).name in err
    samples = Samples.read_csv(out / "samples.csv")
    assert len(samples) >= seen
    t = samples["time"]
    np.testing.assert_allclose(t, np.arange(len(t)) / 20.0, atol=1e-9)
    assert t[-1] < 600.0
    doc = json.loads((out / "run.json").read_text())
    assert doc["status"] == "interrupted" and doc["experiment"] == "experiment3"
    assert doc["mode"] == "lockstep"
    assert doc["interrupted"]["signal"] == signal.Signals(signum).name
    assert doc["interrupted"]["samples_written"] >= seen
    assert not (out / "table3.md").exists()
    assert (out / "notes.txt").read_text() == "the user's own file\n"


def test_a_rerun_clears_the_previous_runs_files(tmp_path: Path) -> None:
    """Files a previous run wrote (listed in its run.json) are removed before the next run, so a
    run with fewer outputs leaves none of the old ones; other files stay."""
    assert cli.main(["experiment", "3", "--out", str(tmp_path), "--no-figures"]) == 0
    assert (tmp_path / "table7.csv").is_file()
    (tmp_path / "mine.txt").write_text("kept")
    assert (
        cli.main(["run", str(builtin_path("experiment1")), "--out", str(tmp_path), "--no-figures"])
        == 0
    )
    assert not (tmp_path / "table7.csv").exists() and (tmp_path / "table1.csv").is_file()
    assert (tmp_path / "mine.txt").read_text() == "kept"
    doc = json.loads((tmp_path / "run.json").read_text())
    assert doc["experiment"] == "experiment1" and doc["status"] == "completed"


def test_interrupted_multiprocess_run_writes_run_json_and_exits_128_plus_signal(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """When the launcher reports an interrupt (exit code 128 + SIGTERM), `run --processes`
    writes run.json with status "interrupted" and mode "processes" and exits 143, not 1."""

    def interrupted_run_processes(spec: ExperimentSpec, out_dir: Path, options: object) -> _Outcome:
        out = Path(out_dir)
        result = run_lockstep(spec.robot, spec.theta0, spec.schedule, 1.0)
        result.samples.write_csv(out / "samples.csv")
        return _Interrupted(out / "samples.csv", out / "joints.csv")

    monkeypatch.setattr(runtime, "run_processes", interrupted_run_processes)
    toml = builtin_path("experiment1")
    code = cli.main(["run", str(toml), "--out", str(tmp_path), "--processes", "--no-figures"])
    assert code == 143
    doc = json.loads((tmp_path / "run.json").read_text())
    assert doc["status"] == "interrupted" and doc["mode"] == "processes"
    assert doc["interrupted"]["signal"] == "SIGTERM"
    assert doc["interrupted"]["samples_written"] == 21
    assert doc["result"]["launcher"]["exit_code"] == 143


@dataclass
class _Interrupted(_Outcome):
    ok: bool = False
    reason: str = "interrupted by SIGTERM"

    def to_json_dict(self) -> dict[str, Any]:
        return {"exit_code": 143, "samples_path": str(self.samples_path)}


def test_the_gif_is_opt_in(tmp_path: Path) -> None:
    """`selfmotion experiment 3` writes its table and figures but no GIF; with --gif it also
    writes experiment3_arm.gif (listed in run.json)."""
    assert cli.main(["experiment", "3", "--out", str(tmp_path / "a"), "--quick"]) == 0
    assert (tmp_path / "a" / "fig09_p.png").is_file()
    assert not (tmp_path / "a" / "experiment3_arm.gif").exists()
    assert cli.main(["experiment", "3", "--out", str(tmp_path / "b"), "--quick", "--gif"]) == 0
    gif = tmp_path / "b" / "experiment3_arm.gif"
    assert gif.read_bytes()[:6] == b"GIF89a"
    assert "experiment3_arm.gif" in json.loads((tmp_path / "b" / "run.json").read_text())["files"]


def test_quiet_turns_the_progress_bar_off(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The command leaves the progress bar to the terminal test (progress=None) unless --quiet
    turns it off (progress=False)."""
    seen: list[object] = []
    real_run = experiments.run

    def spy(*args: Any, **kwargs: Any) -> experiments.RunResult:
        seen.append(kwargs.get("progress"))
        return real_run(*args, **kwargs)

    monkeypatch.setattr(experiments, "run", spy)
    flags = ["--out", str(tmp_path), "--no-figures"]
    assert cli.main(["experiment", "1", *flags]) == 0
    assert cli.main(["experiment", "1", *flags, "--quiet"]) == 0
    assert seen == [None, False]
