"""A kinematic and a physics run of the same experiment overlaid (selfmotion.experiments.overlay;
issue 13 §1): both runs' data in the figures, and experiment 3's hand drift on both arms."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco", reason="the physics arm needs the 'mujoco' extra")
pytest.importorskip("matplotlib", reason="figures need the 'plots' extra")

from selfmotion.errors import ExperimentError
from selfmotion.experiments.overlay import (
    compare_arms,
    hand_drift_series,
    overlay_figures,
    write_overlay,
)
from selfmotion.recording import Samples

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_experiment_3_on_both_arms_overlays_both_runs_and_reports_the_hand_drift(
    tmp_path: Path,
) -> None:
    """compare_arms(3) runs experiment 3 on SimulatedArm and on MujocoArm: the two overlay
    PNGs are real, non-trivial images; the joints figure holds 2n lines whose data are exactly
    the two runs' θ_i(t), and the runs differ (the physics arm is not the kinematic one) by
    less than 0.1 rad (the same experiment); overlay.csv carries both runs' joints and hand
    drift.  The hand drift of experiment 3 (the hand held still during a cycle in p) is printed
    for both arms next to each other and bounded by 2 cm / 0.05 rad on both."""
    comparison = compare_arms(3, tmp_path, quick=True, progress=False)
    sim = comparison.runs["simulated"].samples
    phys = comparison.runs["mujoco"].samples
    for arm in ("simulated", "mujoco"):
        d = comparison.drift[arm]
        print(
            f"experiment 3 hand drift on {arm:9s}: position {d.position_m * 1e3:7.3f} mm, "
            f"orientation {d.orientation_rad * 1e3:7.3f} mrad"
        )
        assert 0.0 < d.position_m < 0.02 and 0.0 < d.orientation_rad < 0.05
    for name in ("overlay_joints.png", "overlay_hand_drift.png"):
        data = (tmp_path / name).read_bytes()
        print(f"{name}: {len(data)} bytes")
        assert data[:8] == PNG_MAGIC and len(data) > 5000

    theta_sim, theta_phys = sim.vector("theta"), phys.vector("theta")
    differ = float(np.abs(theta_sim - theta_phys).max())
    print(f"largest joint difference between the runs: {differ:.2e} rad")
    assert 0.0 < differ < 0.1
    spec = comparison.runs["simulated"].spec
    figures = overlay_figures(spec, {"simulated": sim, "mujoco": phys})
    lines = [line for line in figures["joints"].axes[0].lines if len(line.get_ydata()) == len(sim)]
    assert len(lines) == 2 * spec.robot.n
    plotted = [np.asarray(line.get_ydata()) for line in lines]
    for i in range(spec.robot.n):
        assert any(np.array_equal(y, theta_sim[:, i]) for y in plotted)
        assert any(np.array_equal(y, theta_phys[:, i]) for y in plotted)
    drift_lines = figures["hand_drift"].axes[0].lines
    position_sim, _ = hand_drift_series(sim)
    assert any(np.allclose(line.get_ydata(), position_sim * 1e3) for line in drift_lines)

    with open(tmp_path / "overlay.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(sim)
    column = np.array([float(r["theta_4_mujoco"]) for r in rows])
    np.testing.assert_array_equal(column, theta_phys[:, 3])
    column = np.array([float(r["hand_position_drift_simulated"]) for r in rows])
    np.testing.assert_array_equal(column, position_sim)


def _samples(times: list[float]) -> Samples:
    columns = ["time"] + [f"x_{i}" for i in range(1, 7)] + [f"theta_{i}" for i in range(1, 8)]
    data = np.zeros((len(times), len(columns)))
    data[:, 0] = times
    return Samples(tuple(columns), data)


def test_an_overlay_refuses_unknown_arms_and_runs_sampled_at_different_times(
    tmp_path: Path,
) -> None:
    """An arm name not among the two back-ends, or two runs with different sample times, is a
    clear ExperimentError."""
    from selfmotion.experiment_file import load_experiment

    spec = load_experiment(3)
    with pytest.raises(ExperimentError, match="arms must be among"):
        overlay_figures(spec, {"hardware": _samples([0.0, 0.05])})
    with pytest.raises(ExperimentError, match="different times"):
        write_overlay(
            spec,
            {"simulated": _samples([0.0, 0.05]), "mujoco": _samples([0.0, 0.1])},
            tmp_path,
        )


@pytest.mark.slow
def test_cli_experiment_with_arm_both_writes_each_run_and_the_overlay(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``selfmotion experiment 3 --arm both --out DIR`` exits 0, writes DIR/simulated and
    DIR/mujoco run folders and the overlay files, and prints each arm's hand drift."""
    from selfmotion.cli import main

    code = main(["experiment", "3", "--arm", "both", "--out", str(tmp_path), "--quick", "--quiet"])
    out = capsys.readouterr().out
    print(out)
    assert code == 0
    for arm in ("simulated", "mujoco"):
        assert (tmp_path / arm / "samples.csv").is_file()
        assert f"experiment3 on {arm}: reached, hand drift" in out
    assert (tmp_path / "overlay_joints.png").stat().st_size > 5000
