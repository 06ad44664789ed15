"""The paper's printed experimental results (Sec. 3, Tables 1–9, and numbers from the text).

The values are copied as printed: times in s, x₁, x₂ in rad (rotation vector h, Eq. 40),
x₅, x₆ in m (translation d), p, q, μ, ψ and the joints in rad.  ``cos_mu`` is dimensionless.
The comparison with our runs is in :mod:`selfmotion.experiments.report`.

Column keys (shared with :mod:`selfmotion.experiments.tables`): ``time``, ``x1`` … ``x6``,
``p``, ``q``, ``cos_mu``, ``mu``, ``psi``, ``theta1`` … ``theta7``.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import ExperimentError
from ..kinematics import Chain

#: Column key → (heading as in the paper, unit).
COLUMN_HEADINGS: dict[str, tuple[str, str]] = {
    "time": ("Time", "s"),
    **{f"x{i}": (f"x{i}", "rad" if i <= 3 else "m") for i in range(1, 7)},
    "p": ("p", "rad"),
    "q": ("q", "rad"),
    "cos_mu": ("cos mu", ""),
    "mu": ("mu", "rad"),
    "psi": ("psi", "rad"),
    **{f"theta{i}": (f"theta{i}", "rad") for i in range(1, 8)},
}


def task_units(task_kind: str, m: int) -> tuple[str, ...]:
    """The unit of each task coordinate x_1 … x_m for a task of ``task_kind``.

    spatial x = [h; d] (Eq. 40): rad, rad, rad, m, m, m; planar (w_z, v_x, v_y): rad, m, m;
    point (components of the tip point d): m each.
    """
    if task_kind == "spatial":
        return ("rad",) * 3 + ("m",) * 3
    if task_kind == "planar":
        return ("rad", "m", "m")
    if task_kind == "point":
        return ("m",) * m
    raise ExperimentError(f"unknown task kind {task_kind!r}")


def column_unit(key: str, robot: Chain | None = None) -> str:
    """The unit of table column ``key`` ("" if it has none).

    Without ``robot`` the paper's (a spatial task, revolute joints: :data:`COLUMN_HEADINGS`);
    with it, x_i follows the robot's task kind (:func:`task_units`) and θ_i its joint kind
    (revolute rad, prismatic m).
    """
    if robot is not None:
        for prefix in ("x", "theta"):
            index = key[len(prefix) :]
            if key.startswith(prefix) and index.isdigit() and 1 <= int(index):
                i = int(index) - 1
                if prefix == "x" and i < robot.m:
                    return task_units(robot.task.kind, robot.m)[i]
                if prefix == "theta" and i < robot.n:
                    return "m" if robot.joints[i].kind == "prismatic" else "rad"
    return COLUMN_HEADINGS.get(key, (key, ""))[1]


@dataclass(frozen=True)
class PaperTable:
    """One of the paper's tables: its ``number``, the ``experiment`` (1–5) it belongs to, the
    caption, the column keys (the first is ``time``) and the printed ``rows``."""

    number: int
    experiment: int
    caption: str
    columns: tuple[str, ...]
    rows: tuple[tuple[float, ...], ...]

    @property
    def times(self) -> tuple[float, ...]:
        """The printed times [s]: the settled moments at which the rows were sampled."""
        return tuple(row[0] for row in self.rows)

    def value(self, row: int, column: str) -> float:
        """The printed value in row ``row`` (0-based) and column ``column``."""
        return self.rows[row][self.columns.index(column)]


TABLES: dict[int, PaperTable] = {
    1: PaperTable(
        1,
        1,
        "Values of the Cartesian position for the first experiment.",
        ("time", "x5", "x6"),
        (
            (0.03, 0.6514, -0.1026),
            (0.73, 0.7500, -0.1026),
            (1.60, 0.7500, 0.0000),
            (2.63, 0.6514, 0.0000),
            (3.70, 0.6514, -0.1026),
        ),
    ),
    2: PaperTable(
        2,
        2,
        "Values of the Cartesian orientation for the second experiment.",
        ("time", "x1", "x2"),
        (
            (0.05, 0.0000, 0.0000),
            (1.65, 0.4998, 0.0002),
            (3.15, 0.5001, 0.4999),
            (4.55, 0.0000, 0.5000),
        ),
    ),
    3: PaperTable(
        3,
        3,
        "Values of the self-motion coordinate (p), cos mu, and local coordinates (q) for the "
        "third experiment.",
        ("time", "p", "cos_mu", "q"),
        (
            (0.05, 0.0000, 1.0000, 0.0000),
            (2.05, 1.0000, 0.7699, 1.0778),
            (5.55, -1.0000, 0.7699, -1.0228),
            (7.95, 0.0000, 1.0000, -0.0006),
        ),
    ),
    4: PaperTable(
        4,
        3,
        "Values of the joint angles for the third experiment.",
        ("time", "theta1", "theta3", "theta5", "theta6"),
        (
            (0.05, 0.0000, 0.0000, 0.0000, -0.7854),
            (2.05, 0.8624, 0.4403, -0.8584, -1.3055),
            (5.55, -0.8624, -0.4404, 0.8583, -1.3052),
            (7.95, 0.0004, -0.0008, -0.0028, -0.7853),
        ),
    ),
    5: PaperTable(
        5,
        4,
        "Values of the self-motion coordinate (p), Cartesian position (x6), and local "
        "coordinates (q) for the fourth experiment.",
        ("time", "p", "x6", "q"),
        (
            (0.05, 0.0000, -0.1026, 0.0000),
            (1.85, 1.0001, -0.1026, 1.0772),
            (4.05, 1.0004, 0.0000, 1.1395),
            (6.65, 0.0002, 0.0000, -0.0885),
            (7.55, 0.0000, -0.1026, -0.0887),
        ),
    ),
    6: PaperTable(
        6,
        4,
        "Values of the joint angles for the fourth experiment.",
        ("time", "theta1", "theta3", "theta5", "theta6"),
        (
            (0.05, 0.0000, 0.0000, 0.0000, -0.7854),
            (1.85, 0.8625, 0.4403, -0.8586, -1.3056),
            (4.05, 0.9689, 0.3341, -1.0410, -1.2680),
            (6.65, 0.0002, 0.0000, -0.0006, -0.5953),
            (7.55, 0.0000, 0.0000, 0.0000, -0.7854),
        ),
    ),
    7: PaperTable(
        7,
        3,
        "Values of the self-motion coordinate (p), the angle (mu) between B and C, and the "
        "elbow angle (psi) for the third experiment.",
        ("time", "p", "mu", "psi"),
        (
            (0.05, 0.0000, 0.0000, 0.0000),
            (2.05, 1.0000, 0.6921, 0.8332),
            (5.55, -1.0000, -0.6921, -0.8330),
            (7.95, 0.0000, 0.0000, 0.0000),
        ),
    ),
    8: PaperTable(
        8,
        4,
        "Values of the self-motion coordinate (p), the angle (mu) between B and C, and the "
        "elbow angle (psi) for the fourth experiment.",
        ("time", "p", "mu", "psi"),
        (
            (0.05, 0.0000, 0.0000, 0.0000),
            (1.85, 1.0001, 0.6923, 0.8331),
            (4.05, 1.0004, 0.7513, 0.8922),
            (6.65, 0.0002, 0.2472, 0.0002),
            (7.55, 0.0000, 0.0000, 0.0000),
        ),
    ),
    9: PaperTable(
        9,
        5,
        "Values of the self-motion coordinate (p), Cartesian position (x6), the angle (mu) "
        "between B and C, and the elbow angle (psi) for the fifth experiment.",
        ("time", "p", "x6", "mu", "psi"),
        (
            (0.07, 0.0000, -0.1026, 0.0000, 0.0000),
            (2.30, 1.0000, -0.1026, 0.6921, 0.8330),
            (5.80, 0.9999, 0.2000, 0.9350, 1.0736),
            (10.13, 0.0244, 0.2000, 1.0042, 0.0220),
        ),
    ),
}

#: The paper's tables for each experiment, in the order they are printed.
EXPERIMENT_TABLES: dict[int, tuple[int, ...]] = {
    1: (1,),
    2: (2,),
    3: (3, 4, 7),
    4: (5, 6, 8),
    5: (9,),
}

#: The paper's figures for each experiment: figure number → the plotted quantity.
EXPERIMENT_FIGURES: dict[int, dict[int, str]] = {
    1: {5: "x5", 6: "x6"},
    2: {7: "x1", 8: "x2"},
    3: {
        9: "p",
        10: "goal_time",
        11: "q_minus_p",
        12: "cos_mu",
        13: "joint1_velocity",
        14: "epsilon",
    },
    4: {15: "p", 16: "x6", 17: "q_minus_p"},
    5: {},
}


@dataclass(frozen=True)
class PaperFacts:
    """Numbers the paper gives in its text (Sec. 3) rather than in a table."""

    #: Goal durations range from 0.83 s to 4.33 s [s].
    goal_duration_range_s: tuple[float, float] = (0.83, 4.33)
    #: Joint 1's speed limit, 1.2 rad/s (70°/s) (Fig. 13).
    joint1_speed_limit: float = 1.2
    #: Experiment 3: joint 1's target velocity is at the limit from 2.72 s to 4.52 s (Fig. 13).
    joint1_at_limit_s: tuple[float, float] = (2.72, 4.52)
    #: Experiment 3: p overshoots −1 at 4.35 s; Goal Time jumps from 0.05 s to 0.12 s (Fig. 10).
    overshoot_time_s: float = 4.35
    #: Experiment 3: ε varies from 0.35 to 0.39 (Fig. 14).
    epsilon_range: tuple[float, float] = (0.35, 0.39)
    #: Experiment 3: μ = 0.69 rad (40°) at p = ±1.
    mu_at_unit_p: float = 0.69
    #: Experiment 4: q goes 0 → 1.08 (p to 1), → 1.14 (x6 up), → −0.09 (p to 0), then stays.
    experiment4_q_path: tuple[float, float, float, float] = (0.0, 1.08, 1.14, -0.09)
    #: Experiment 1: x5 is perturbed while x6 moves, near 1.0 s and 3.5 s (Fig. 5).
    experiment1_perturbed_at_s: tuple[float, float] = (1.0, 3.5)
    #: Experiment 2: x1 is perturbed when x2 changes a lot, near 2 s and 5 s (Figs. 7–8).
    experiment2_perturbed_at_s: tuple[float, float] = (2.0, 5.0)
    #: Experiment 3: the measured joint-1 speed alternates between 1.3 rad/s and 0 (Fig. 13).
    joint1_measured_peak: float = 1.3


FACTS = PaperFacts()


def tables_of(experiment: int) -> tuple[PaperTable, ...]:
    """The paper's tables of experiment 1–5."""
    if experiment not in EXPERIMENT_TABLES:
        raise ExperimentError(f"the paper has experiments 1-5, not {experiment!r}")
    return tuple(TABLES[n] for n in EXPERIMENT_TABLES[experiment])


def experiment_number(name: str) -> int | None:
    """1–5 for the built-in names ``experiment1`` … ``experiment5``, else None."""
    prefix = "experiment"
    if name.startswith(prefix) and name[len(prefix) :] in {"1", "2", "3", "4", "5"}:
        return int(name[len(prefix) :])
    return None


__all__ = [
    "COLUMN_HEADINGS",
    "EXPERIMENT_FIGURES",
    "EXPERIMENT_TABLES",
    "FACTS",
    "TABLES",
    "PaperFacts",
    "PaperTable",
    "column_unit",
    "experiment_number",
    "tables_of",
    "task_units",
]
