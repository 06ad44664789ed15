"""The ``selfmotion`` command: experiment, run (lock-step or --processes) and report.

The multi-process run is replaced by a recording stand-in: the real system has its own tests
(tests/test_runtime_system.py).  Here we only check that --processes hands the parsed spec
and the folder to ``selfmotion.runtime.run_processes`` and builds the folder from its samples.

Run time: about 5 s.
"""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

import selfmotion
from selfmotion import cli, experiments, runtime
from selfmotion.experiment_file import ExperimentSpec, builtin_path
from selfmotion.lockstep import run_lockstep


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

    def fake_run_processes(spec: ExperimentSpec, out_dir: Path) -> _Outcome:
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
