"""The leaderboard's learners and grids: what :mod:`training.leaderboard` trains, on which tasks, for how long.

Both are data, one TOML file each, validated on load: ``training/conf/learners/<name>.toml`` (a
:class:`Learner`: its description, the reasons for its settings in ``notes``, its :class:`~training.config.TrainConfig`
settings, per-interface differences) and ``training/conf/grids/<name>.toml`` (a grid: ``[[cell]]`` tables, each a
:class:`Cell`, other grids' cells through ``include``, and ``[every_task_and_learner]`` for the ``full`` grid).
:data:`LEARNERS` and :data:`GRIDS` are what ``python -m training.leaderboard --grid`` runs.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from baselines import POLICY_NAMES, VELOCITY_POLICY_NAMES
from sync_formation_env.tasks import make_task, task_ids

__all__ = ["Learner", "LEARNERS", "Cell", "GRIDS", "CONF", "load_learner", "load_learners", "load_grid",
           "grid_description", "learner_table", "grid_table"]


@dataclass(frozen=True)
class Learner:
    """A reference learner: its training settings (the same on every task unless the task forbids them).

    :param name: row name in the leaderboard.
    :param description: one line for the docs.
    :param settings: :class:`~training.config.TrainConfig` fields.
    :param interfaces: the action interfaces it can train on.
    :param per_interface: settings that differ by action interface (``{"velocity": {...}}``).
    :param discount_horizon_s: look-ahead of the discount [s] (``None``: ``gamma`` as in ``settings``).
    :param gae_horizon_s: look-ahead of GAE's ``λ`` [s] (``None``: ``gae_lambda`` as in ``settings``).
    :param exploration_hold_s: per action interface, how long the exploration noise is held [s]: gSDE with
        its noise redrawn every ``round(hold / control_dt)`` control steps where that is more than one.
    :param superseded: a learner kept for the rows measured with it, left out of the ``full`` grid.
    """

    name: str
    description: str
    settings: dict[str, Any] = field(default_factory=dict)
    interfaces: tuple[str, ...] = ("torque", "velocity")
    per_interface: dict[str, dict[str, Any]] = field(default_factory=dict)
    discount_horizon_s: float | None = 5.0
    gae_horizon_s: float | None = 1.0
    exploration_hold_s: dict[str, float] = field(default_factory=dict)
    #: kept for the rows measured with it; the ``full`` grid leaves it out
    superseded: bool = False

    def settings_for(self, interface: str, control_dt: float) -> dict[str, Any]:
        """The training settings on a task with action interface ``interface`` and policy step ``control_dt``.

        With ``discount_horizon_s`` (``gae_horizon_s``) set, ``γ = 1 − control_dt / horizon`` (and GAE's
        ``λ`` likewise): the same look-ahead in seconds at every control rate (5 s: γ = 0.99 at 50 ms,
        0.999 at 5 ms — a fixed γ = 0.99 at 5 ms would see 0.5 s ahead). A residual held ``k`` control
        steps makes one learner step ``k·control_dt`` long.
        """
        out = {**self.settings, **self.per_interface.get(interface, {})}
        if out.get("mode") == "residual":  # a learner step spans the residual hold
            control_dt = control_dt * int(out.get("residual_hold", 1))
        if self.discount_horizon_s is not None:
            out["gamma"] = 1.0 - control_dt / self.discount_horizon_s
        if self.gae_horizon_s is not None:
            out["gae_lambda"] = 1.0 - control_dt / self.gae_horizon_s
        hold = self.exploration_hold_s.get(interface)
        if hold is not None and round(hold / control_dt) > 1:
            out["sde_sample_freq"] = round(hold / control_dt)
        return out


@dataclass(frozen=True)
class Cell:
    """One cell of a grid: a learner on a task, with its training seeds and budget.

    :param task: task id.
    :param learner: a :data:`LEARNERS` name.
    :param seeds: training seeds.
    :param robot_steps: training budget per seed [robot-steps].
    :param time_budget_s: wall-clock cap per seed [s] (``inf``: none).
    :param base: a residual learner's base law, a torque law of ``baselines.POLICY_NAMES`` (``None``: the
        task's best torque law, chosen on validation when the grid runs). A cell with its own base is its
        own row (:attr:`label`); every residual run carries its base in its name (:meth:`trial_name`), so
        rows over different bases never share a run.
    """

    task: str
    learner: str
    seeds: tuple[int, ...]
    robot_steps: int
    time_budget_s: float = math.inf
    base: str | None = None

    def __post_init__(self) -> None:
        make_task(self.task)  # raises for an unknown id
        if self.learner not in LEARNERS:
            raise ValueError(f"unknown learner {self.learner!r}; learners: {', '.join(LEARNERS)}")
        iface = make_task(self.task).config.action_interface
        if iface not in LEARNERS[self.learner].interfaces:
            raise ValueError(f"learner {self.learner!r} cannot train on {self.task!r} ({iface} actions)")
        if not self.seeds or self.robot_steps < 1:
            raise ValueError(f"a cell needs training seeds and a budget >= 1, got {self.seeds!r}, {self.robot_steps}")
        if self.base is not None:
            if LEARNERS[self.learner].settings.get("mode") != "residual":
                raise ValueError(f"base= is for residual learners; {self.learner!r} learns from scratch")
            torque_laws = [n for n in POLICY_NAMES if n not in VELOCITY_POLICY_NAMES and n not in ("zero", "random")]
            if self.base not in torque_laws:
                raise ValueError(f"unknown base law {self.base!r}; torque laws: {', '.join(torque_laws)}")

    @property
    def label(self) -> str:
        """The row's policy name: the learner's, with ``over <base>`` when the cell names its base."""
        return self.learner if self.base is None else f"{self.learner} over {self.base}"

    def trial_name(self, seed: int, best_torque: str | None = None) -> str:
        """The run name of training seed ``seed``. A residual run carries its base law in its name — the
        cell's own, else ``best_torque`` (the task's best torque law when the grid runs) — so that a run over
        one law is never taken for a run over another when the best law changes."""
        base = self.base or best_torque
        resid = LEARNERS[self.learner].settings.get("mode") == "residual"
        return f"{self.learner}_{self.task}{f'_{base}' if resid and base else ''}_s{seed}"


#: the folder of the learner and grid files (``<name>.toml`` each)
CONF = Path(__file__).resolve().parent / "conf"
_LEARNER_KEYS = {"description", "notes", "interfaces", "discount_horizon_s", "gae_horizon_s", "superseded", "settings",
                 "per_interface", "exploration_hold_s"}  # fmt: skip
_GRID_KEYS = {"description", "include", "cell", "every_task_and_learner"}
_CELL_KEYS = {"task", "learner", "seeds", "robot_steps", "time_budget_s", "base"}


def _read(path: Path) -> dict[str, Any]:
    try:
        import tomllib
    except ImportError:  # pragma: no cover - Python 3.10 (the train extra installs tomli there)
        import tomli as tomllib  # type: ignore[no-redef]
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"{path}: cannot read it as TOML ({exc})") from None


def _unknown(path: Path, where: str, got: dict[str, Any], allowed: set[str]) -> None:
    extra = sorted(set(got) - allowed)
    if extra:
        raise ValueError(f"{path}: unknown key(s) {extra} in {where}; allowed: {', '.join(sorted(allowed))}")


def load_learner(path: str | Path) -> Learner:
    """A :class:`Learner` from its TOML file (``conf/learners/<name>.toml``; the name is the file's stem).

    :raises ValueError: the file cannot be read, has an unknown key, or a value of the wrong type (naming it).
    """
    path = Path(path)
    d = _read(path)
    _unknown(path, "the learner", d, _LEARNER_KEYS)
    if not isinstance(d.get("description"), str) or not isinstance(d.get("settings", {}), dict):
        raise ValueError(f"{path}: a learner needs a description (a string) and a [settings] table")
    from .config import TrainConfig

    fields = set(TrainConfig.__dataclass_fields__)
    for where, table in [("settings", d.get("settings", {})), *((f"per_interface.{k}", v)
                         for k, v in d.get("per_interface", {}).items())]:  # fmt: skip
        _unknown(path, f"[{where}] (TrainConfig fields)", table, fields)
    interfaces = tuple(d.get("interfaces", ("torque", "velocity")))
    if not interfaces or not set(interfaces) <= {"torque", "velocity"}:
        raise ValueError(f"{path}: interfaces must be a non-empty list of 'torque' and 'velocity', got {interfaces}")
    return Learner(
        path.stem, d["description"], dict(d.get("settings", {})), interfaces,
        {k: dict(v) for k, v in d.get("per_interface", {}).items()}, float(d.get("discount_horizon_s", 5.0)),
        float(d.get("gae_horizon_s", 1.0)), dict(d.get("exploration_hold_s", {})), bool(d.get("superseded", False)),
    )  # fmt: skip


def load_learners(folder: str | Path = CONF / "learners") -> dict[str, Learner]:
    """Every learner file of ``folder``, by name (sorted)."""
    return {p.stem: load_learner(p) for p in sorted(Path(folder).glob("*.toml"))}


#: the reference learners, from ``conf/learners/*.toml``; hyper-parameters documented in docs/leaderboard.md
LEARNERS: dict[str, Learner] = load_learners()


def load_grid(path: str | Path, _seen: tuple[str, ...] = ()) -> list[Cell]:
    """The cells of a grid file (``conf/grids/<name>.toml``): the cells of its ``include`` grids first, then its
    ``[[cell]]`` tables, then, with ``[every_task_and_learner]``, one cell for every task × non-superseded
    learner that fits it and is not already there. Every cell is validated (:class:`Cell`).

    :raises ValueError: unreadable file, unknown key, an include cycle, or an invalid cell (with its index).
    """
    path = Path(path)
    if path.stem in _seen:
        raise ValueError(f"{path}: include cycle {' -> '.join((*_seen, path.stem))}")
    d = _read(path)
    _unknown(path, "the grid", d, _GRID_KEYS)
    cells: list[Cell] = []
    for name in d.get("include", []):
        cells += load_grid(path.parent / f"{name}.toml", (*_seen, path.stem))
    for k, c in enumerate(d.get("cell", [])):
        _unknown(path, f"cell {k}", c, _CELL_KEYS)
        try:
            cells.append(Cell(c["task"], c["learner"], tuple(c["seeds"]), int(c["robot_steps"]),
                              float(c.get("time_budget_s", math.inf)), c.get("base")))  # fmt: skip
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{path}: cell {k} is invalid: {exc}") from None
    rule = d.get("every_task_and_learner")
    if rule is not None:
        done = {(c.task, c.learner) for c in cells}
        for tid in task_ids():
            iface = make_task(tid).config.action_interface
            for name, learner in LEARNERS.items():
                if iface in learner.interfaces and (tid, name) not in done and not learner.superseded:
                    cells.append(Cell(tid, name, tuple(rule["seeds"]), int(rule["robot_steps"]),
                                      float(rule.get("time_budget_s", math.inf))))  # fmt: skip
    return cells


def _cell(text: str) -> str:
    """``text`` safe inside a Markdown table cell."""
    return text.replace("|", "\\|")


def learner_table() -> str:
    """The Markdown table of the learners (docs/learners.md shows it; a test keeps them equal)."""
    rows = ["| learner | what it is | interfaces | algorithm, settings |", "|---|---|---|---|"]
    for name, lr in LEARNERS.items():
        s = lr.settings
        keys = ("num_envs", "n_steps", "n_epochs", "batch_size", "learning_rate", "net_arch")
        shown = ", ".join(f"{k} {s[k]}" for k in keys if k in s)
        extra = [k for k in ("mirror_symmetry", "potential_shaping", "residual_hold", "alpha", "stagger_starts",
                             "learning_rate_schedule", "bound_loss_coef") if k in s]  # fmt: skip
        shown += "".join(f", {k} {s[k]}" for k in extra)
        mark = " (superseded)" if lr.superseded else ""
        rows.append(f"| `{name}`{mark} | {_cell(lr.description)} | {', '.join(lr.interfaces)} | "
                    f"{s.get('algo', '?')} {s.get('mode', '')}: {shown} |")  # fmt: skip
    return "\n".join(rows)


def grid_table() -> str:
    """The Markdown table of the grids (docs/learners.md): cells, seeds, budget."""
    rows = ["| grid | cells | what it is |", "|---|---|---|"]
    for name, build in GRIDS.items():
        rows.append(f"| `{name}` | {len(build())} | {_cell(grid_description(name))} |")
    return "\n".join(rows)


def grid_description(name: str) -> str:
    """The description line of grid ``name``."""
    return str(_read(CONF / "grids" / f"{name}.toml").get("description", ""))


#: named grids, each ``conf/grids/<name>.toml`` (``smoke``: CI, a minute; ``measured``: the numbers of
#: docs/leaderboard.md; ``acceptance``: the rows the goals are judged on; ``full``: every task × learner; ``budget``,
#: ``shaping``, ``procedural``, ``robust``, ``formation``: the studies of docs/leaderboard.md and docs/formation.md).
#: Each value builds the grid's cells when called.
GRIDS: dict[str, Any] = {p.stem: functools.partial(load_grid, p) for p in sorted((CONF / "grids").glob("*.toml"))}
