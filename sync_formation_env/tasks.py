"""The task suite: versioned, fully specified RL tasks (``paper-vel-50ms-v0``, ...).

A scenario preset (:mod:`sync_formation_env.scenarios`) says what the robots face; a **task** fixes
everything else a learning result depends on — the control rate, the action interface, the horizon,
the reward, the reset noise — and the seeds it is judged on. Its id spells the scenario, the
interface and the control step: ``<scenario>-<torque|vel>-<control step>-v<version>``.

| setting | value in every task |
|---|---|
| reward | :meth:`RewardWeights.bounded() <sync_formation_env.config.RewardWeights.bounded>`: bounded per step, termination penalty on (ending early never pays) |
| horizon | the scenario's (10 s) |
| reset noise | initial positions ±N(0, 5 cm), headings ±N(0, 0.05 rad), so that seeds differ |
| error bound | 10 m (``max_position_error``), termination |
| evaluation seeds | :data:`TEST_SEEDS` (32 episodes, used once, for the final table) |
| validation seeds | :data:`VALIDATION_SEEDS` (16 episodes, for every choice: checkpoints, hyper-parameters) |
| training seeds | ``1_000_000 + 1000·seed + j`` (``training.train``; disjoint from both sets above) |

The **analytic references** (the synchronous controller and its ablations) command wheel torques
at the physics rate, 5 ms. On a velocity task, or a torque task with a coarser step, they run on
:meth:`Task.reference_config` — the same scenario, physics, reset noise and seeds, with torque actions
every 5 ms — which is the "deployed" analytic law a learned policy is compared with. The metrics that
rank policies (RMS position error, ...) are defined on the physical trajectories, not on the reward.

Versioning follows PettingZoo: the version goes up when a default that can change learning results
changes (dynamics, observation, reward, termination, episode length, the seed → initial-state
mapping); old versions stay constructible by their full id. Opt-in keyword overrides do not bump
it (and make the result a different, unranked configuration).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from .config import EnvConfig, RewardWeights
from .disturbances import DisturbanceSpec
from .scenarios import FORMATION_EVENTS, FORMATION_GENERALISATION_EVENTS, make_config
from .seeds import FINAL_SEEDS, GENERALISATION_SEEDS, TEST_SEEDS, VALIDATION_SEEDS

__all__ = [
    "RANKING_METRICS",
    "RankingMetric",
    "Task",
    "TaskSpec",
    "TASKS",
    "TEST_SEEDS",
    "VALIDATION_SEEDS",
    "make_task",
    "register_task",
    "task_ids",
]


_RESET_NOISE = {"init_position_noise": 0.05, "init_heading_noise": 0.05}

#: the metrics a task can rank on (lower is better): the keys of ``evaluation.metrics``
RANKING_METRICS = ("rms_position_error", "formation_cost")
RANKING_WINDOWS = ("episode", "first_event")


@dataclass(frozen=True)
class RankingMetric:
    """What a task ranks policies on (lower is better), computed on the physical trajectory.

    ``rms_position_error``: ``sqrt(mean_{t,i} ‖e_i‖²)`` over the whole episode. ``formation_cost``:
    ``J = sqrt(mean_{t,i} ‖e_i‖² + w_ε · mean_{t,i} ‖ε_i‖²)`` over the robots and over the instants from
    ``window`` on (``"first_event"``: from the start of the episode's first drawn event, so that the start-up
    transient does not dominate).

    :param name: one of :data:`RANKING_METRICS`.
    :param sync_weight: ``w_ε`` of the formation cost (>= 0; 0 for ``rms_position_error``).
    :param window: ``"episode"`` or ``"first_event"`` (the formation cost's).
    """

    name: str = "rms_position_error"
    sync_weight: float = 0.0
    window: str = "episode"

    def __post_init__(self) -> None:
        if self.name not in RANKING_METRICS:
            raise ValueError(f"RankingMetric.name must be one of {RANKING_METRICS}, got {self.name!r}")
        if self.window not in RANKING_WINDOWS:
            raise ValueError(f"RankingMetric.window must be one of {RANKING_WINDOWS}, got {self.window!r}")
        w = self.sync_weight
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not 0 <= w < math.inf:
            raise ValueError(f"RankingMetric.sync_weight must be a finite number >= 0, got {w!r}")
        if self.name == "rms_position_error" and (w != 0 or self.window != "episode"):
            raise ValueError("rms_position_error is over the whole episode and has no sync_weight")

    def describe(self) -> str:
        """One line for the task table."""
        if self.name == "rms_position_error":
            return "RMS e"
        window = "from the first event" if self.window == "first_event" else "whole episode"
        return f"J, w_ε = {self.sync_weight:g}, {window}"


@dataclass(frozen=True)
class TaskSpec:
    """The definition of one task version.

    :param name: the id without its version, e.g. ``"paper-vel-50ms"``.
    :param version: the version number (``-v<version>`` in the id).
    :param scenario: the scenario preset it builds on.
    :param action_interface: ``"torque"`` or ``"velocity"``.
    :param control_dt: the policy's step [s], a multiple of the physics step.
    :param description: one line for the task table.
    :param settings: further :class:`EnvConfig` settings (reward, reset noise, scenario adjustments).
    :param reference_settings: settings that differ on :meth:`Task.reference_config` (those counted in
        control steps — impulses, message delays — restated for the 5 ms step).
    :param test_seeds: episodes of the final evaluation.
    :param validation_seeds: episodes for every choice made during development.
    :param formations: for a procedural task, the :class:`~sync_formation_env.procedural.FormationRanges`
        its formations are drawn from (``None``: the scenario's one formation).
    :param train_formations: formation seeds trained on (procedural task).
    :param validation_formations: formation seeds of the validation episodes, never trained on (one
        episode each, with the matching validation seed).
    :param test_formations: formation seeds of the test episodes (one each, with the matching test seed).
    :param metric: what the task ranks on (:class:`RankingMetric`; default RMS position error).
    :param generalisation_settings: settings of the ``"generalisation"`` split (e.g. an event kind that training
        and validation never draw); empty: the task has no such split.
    :param generalisation_seeds: its episodes (one per test formation on a procedural task).
    :param final_seeds: the sealed final split's episodes (:data:`~sync_formation_env.seeds.FINAL_SEEDS`).
    :param final_formations: its formations on a procedural task (from the ``final`` range; default: the first 32).
    """

    name: str
    version: int
    scenario: str
    action_interface: str
    control_dt: float
    description: str
    settings: Mapping[str, Any] = field(default_factory=dict)
    reference_settings: Mapping[str, Any] = field(default_factory=dict)
    test_seeds: tuple[int, ...] = TEST_SEEDS
    validation_seeds: tuple[int, ...] = VALIDATION_SEEDS
    formations: Any = None
    train_formations: tuple[int, ...] = ()
    validation_formations: tuple[int, ...] = ()
    test_formations: tuple[int, ...] = ()
    metric: RankingMetric = field(default_factory=RankingMetric)
    generalisation_settings: Mapping[str, Any] = field(default_factory=dict)
    generalisation_seeds: tuple[int, ...] = GENERALISATION_SEEDS
    final_seeds: tuple[int, ...] = FINAL_SEEDS
    final_formations: tuple[int, ...] = ()

    @property
    def id(self) -> str:
        """The versioned id, ``<name>-v<version>``."""
        return f"{self.name}-v{self.version}"

    @property
    def procedural(self) -> bool:
        """Whether the task draws its formations (:mod:`sync_formation_env.procedural`)."""
        return self.formations is not None


class Task:
    """One task: its settings, its seeds and its three faces (PettingZoo, batched, and — in
    :mod:`training.sb3.vec_env` — the SB3 VecEnv).

    :param spec: the task definition.
    :param overrides: opt-in :class:`EnvConfig` settings on top of the task's (the result is no
        longer the ranked task; :attr:`overridden` says so).
    """

    def __init__(self, spec: TaskSpec, **overrides: Any) -> None:
        self.spec = spec
        self.overrides = dict(overrides)
        #: the task's settings (a procedural task: those of its first training formation)
        self.base_config: EnvConfig = make_config(
            spec.scenario,
            **{
                "action_interface": spec.action_interface,
                "control_dt": spec.control_dt,
                **spec.settings,
                **overrides,
            },
        )
        self.config: EnvConfig = self._formation(spec.train_formations[0]) if spec.procedural else self.base_config

    def _formation(self, seed: int) -> EnvConfig:
        from .procedural import generate_formation

        return generate_formation(seed, self.spec.formations, base=self.base_config)

    def formation_configs(self, which: str = "train") -> list[EnvConfig]:
        """The settings of each formation of ``which`` (``"train"``, ``"validation"``, ``"test"``); a task
        with one formation has one of each."""
        if which not in ("train", "validation", "test", "final"):
            raise ValueError(f"which must be 'train', 'validation', 'test' or 'final', got {which!r}")
        if not self.spec.procedural:
            return [self.config]
        if which == "final":
            from .procedural import formation_seeds

            return [self._formation(s) for s in (self.spec.final_formations or formation_seeds("final", 32))]
        seeds = {"train": self.spec.train_formations, "validation": self.spec.validation_formations,
                 "test": self.spec.test_formations}[which]  # fmt: skip
        return [self._formation(s) for s in seeds]

    def episodes(self, split: str, *, reference: bool = False) -> list[tuple[EnvConfig, int]]:
        """``(settings, episode seed)`` of every episode of ``split``.

        :param split: ``"validation"``, ``"test"``, ``"final"`` (the sealed final split: new seeds and, on a
            procedural task, new formations; :mod:`training.final` scores it once), ``"generalisation"`` (tasks with generalisation settings: the
            test formations under those settings, on :data:`~sync_formation_env.seeds.GENERALISATION_SEEDS`) or
            (procedural tasks) ``"train_formations"`` — the test seeds on the formations trained on, to measure
            the generalisation gap.
        :param reference: the analytic torque laws' settings (:meth:`reference_config`) instead.
        """
        if split == "generalisation" and self.spec.generalisation_settings:
            configs = [dataclasses.replace(c, **self.spec.generalisation_settings)
                       for c in self.formation_configs("test")]  # fmt: skip
            if reference:
                configs = [self._reference_of(c) for c in configs]
            seeds = self.spec.generalisation_seeds
            if not self.spec.procedural:
                return [(configs[0], s) for s in seeds]
            return [(configs[k % len(configs)], s) for k, s in enumerate(seeds[: len(configs)])]
        if split == "validation":
            seeds, which = self.validation_seeds, "validation"
        elif split == "test":
            seeds, which = self.test_seeds, "test"
        elif split == "final":
            seeds, which = self.spec.final_seeds, "final"
        elif split == "train_formations" and self.spec.procedural:
            seeds, which = self.test_seeds, "train"
        else:
            raise ValueError(f"split must be one of {self.splits} for task {self.id}, got {split!r}")
        configs = self.formation_configs(which)
        if reference:
            configs = [self._reference_of(c) for c in configs]
        if not self.spec.procedural:
            return [(configs[0], s) for s in seeds]
        return [(configs[k % len(configs)], s) for k, s in enumerate(seeds[: max(len(configs), 1)])]

    @property
    def id(self) -> str:
        return self.spec.id

    @property
    def splits(self) -> tuple[str, ...]:
        """The evaluation splits of this task."""
        out = ("validation", "test", "final")
        if self.spec.generalisation_settings:
            out += ("generalisation",)
        if self.spec.procedural:
            out += ("train_formations",)
        return out

    @property
    def metric(self) -> RankingMetric:
        """What the task ranks on."""
        return self.spec.metric

    @property
    def overridden(self) -> bool:
        """Whether keyword overrides changed the task's settings."""
        return bool(self.overrides)

    @property
    def test_seeds(self) -> tuple[int, ...]:
        return self.spec.test_seeds

    @property
    def validation_seeds(self) -> tuple[int, ...]:
        return self.spec.validation_seeds

    def reference_config(self) -> EnvConfig:
        """The task's physics and seeds with torque actions every physics step: where the analytic laws run."""
        return self._reference_of(self.config)

    def _reference_of(self, config: EnvConfig) -> EnvConfig:
        fix = {k: v for k, v in self.spec.reference_settings.items() if k not in self.overrides}
        return dataclasses.replace(config, action_interface="torque", frame_skip=1, **fix)

    def parallel_env(self, **kwargs: Any) -> Any:
        """The PettingZoo ``ParallelEnv`` of the task (``render_mode`` etc. as keywords)."""
        from .env import SyncFormationEnv

        return SyncFormationEnv(self.config, **kwargs)

    def batched_env(self, num_envs: int, **kwargs: Any) -> Any:
        """The :class:`~sync_formation_env.vector.BatchedEnv` of the task with ``num_envs`` environments.

        A procedural task gives a :class:`~sync_formation_env.multi.ConcatBatchedEnv`: environment ``j``
        runs training formation ``j mod K`` (``K`` formations; with fewer environments than formations,
        only the first ``num_envs`` formations are used).
        """
        from .vector import BatchedEnv

        if not self.spec.procedural:
            return BatchedEnv(num_envs, self.config, **kwargs)
        from .multi import ConcatBatchedEnv

        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        configs = self.formation_configs("train")
        counts = [len(range(k, num_envs, len(configs))) for k in range(len(configs))]
        return ConcatBatchedEnv([BatchedEnv(n, c, **kwargs) for c, n in zip(configs, counts, strict=True) if n])

    def __repr__(self) -> str:
        extra = f", overrides={self.overrides}" if self.overrides else ""
        return f"Task({self.id!r}{extra})"


TASKS: dict[str, TaskSpec] = {}


def register_task(spec: TaskSpec) -> TaskSpec:
    """Add a task version to the registry; an id can be registered once."""
    if spec.id in TASKS:
        raise ValueError(f"task {spec.id!r} is already registered")
    try:  # fail at registration, not at first use
        Task(spec)
    except ValueError as exc:
        raise ValueError(f"task {spec.id!r} is invalid: {exc}") from None
    TASKS[spec.id] = spec
    return spec


def task_ids(*, latest_only: bool = True) -> tuple[str, ...]:
    """The registered ids (by default only the newest version of each name)."""
    if not latest_only:
        return tuple(TASKS)
    newest: dict[str, TaskSpec] = {}
    for spec in TASKS.values():
        if spec.name not in newest or spec.version > newest[spec.name].version:
            newest[spec.name] = spec
    return tuple(s.id for s in newest.values())


def make_task(task_id: str, **overrides: Any) -> Task:
    """The task ``task_id`` (``"paper-vel-50ms-v0"``; without ``-v<k>`` the newest version).

    :param overrides: opt-in :class:`EnvConfig` settings (``render_mode`` is not one: pass it to the faces).
    :raises ValueError: unknown id, with the registered ones.
    """
    if not isinstance(task_id, str):
        raise ValueError(f"task id must be a string, got {task_id!r}")
    spec = TASKS.get(task_id)
    if spec is None:
        versions = [s for s in TASKS.values() if s.name == task_id]
        if versions:
            spec = max(versions, key=lambda s: s.version)
    if spec is None:
        raise ValueError(f"unknown task {task_id!r}; registered: {', '.join(task_ids())}")
    return Task(spec, **overrides)


# --- the suite -------------------------------------------------------------------------------------
def _ms(dt: float) -> str:
    return f"{round(dt * 1000):d}ms"


def _slippery_at(control_dt: float) -> dict[str, Any]:
    """The ``slippery`` pushes with the impulse restated for ``control_dt``: an impulse acts for one control
    step, so its force is scaled to deliver the preset's 20 N·s at every control rate."""
    base = make_config("slippery")
    pushes = []
    for d in base.disturbances:
        if d.kind == "impulse":
            f = tuple(x * base.control_dt / control_dt for x in d.force)
            d = dataclasses.replace(d, force=f)  # type: ignore[arg-type]
        pushes.append(d)
    return {"disturbances": DisturbanceSpec(pushes=tuple(pushes))}


def _noisy_at(control_dt: float) -> dict[str, Any]:
    """The ``noisy`` sensing with the message latency restated in control steps (at least one)."""
    base = make_config("noisy")
    latency = base.sensing.message_delay * base.control_dt  # 20 ms
    steps = max(1, math.ceil(latency / control_dt - 1e-9))
    return {"sensing": dataclasses.replace(base.sensing, message_delay=steps)}


_SCENARIO_NOTES: dict[str, str] = {
    "paper": "the paper's run: 4 robots, ellipse → pinched diamond",
    "asymmetric": "5 unevenly spaced robots: the coupling matters",
    "mismatch": "per-robot mass/inertia/geometry drawn at reset, 30 N·m",
    "noisy": "sensor noise, late and dropped neighbour messages",
    "slippery": "friction-limited grip (μ = 0.3) and pushes",
}
_ADJUST: dict[str, Callable[[float], dict[str, Any]]] = {"slippery": _slippery_at, "noisy": _noisy_at}


def _register_suite() -> None:
    variants = (("torque", 0.005), ("velocity", 0.05))
    for scenario, note in _SCENARIO_NOTES.items():
        for interface, dt in variants:
            settings: dict[str, Any] = {"reward": RewardWeights.bounded(), **_RESET_NOISE}
            reference: dict[str, Any] = {}
            if scenario in _ADJUST:
                settings.update(_ADJUST[scenario](dt))
                reference = _ADJUST[scenario](0.005)
            short = "vel" if interface == "velocity" else "torque"
            register_task(
                TaskSpec(
                    name=f"{scenario}-{short}-{_ms(dt)}",
                    version=0,
                    scenario=scenario,
                    action_interface=interface,
                    control_dt=dt,
                    description=note,
                    settings=settings,
                    reference_settings=reference,
                )
            )
    from .procedural import FormationRanges, formation_seeds

    register_task(
        TaskSpec(
            name="procedural-vel-50ms",
            version=0,
            scenario="paper",
            action_interface="velocity",
            control_dt=0.05,
            description="4 robots on drawn formations (shape, size, schedule, moving centre): "
            "16 trained on, unseen ones for validation and test",
            settings={"reward": RewardWeights.bounded(), **_RESET_NOISE},
            formations=FormationRanges(n_robots=(4, 4)),
            train_formations=formation_seeds("train", 16),
            validation_formations=formation_seeds("validation", 16),
            test_formations=formation_seeds("test", 32),
        )
    )
    register_task(
        TaskSpec(
            name="paper-torque-50ms",
            version=0,
            scenario="paper",
            action_interface="torque",
            control_dt=0.05,
            description="the paper's run with wheel torques held for 50 ms",
            settings={"reward": RewardWeights.bounded(), **_RESET_NOISE},
        )
    )


#: the formation tasks' ranking: the formation cost with w_ε = 1 from the first event on
FORMATION_METRIC = RankingMetric("formation_cost", sync_weight=1.0, window="first_event")
#: their reward: the bounded one with the synchronisation term as heavy as the position term and sharp at the
#: scale of the errors ranked (σ_ε = 0.2 m: an ε of 4 cm costs 0.04 a step, six times the position term's)
FORMATION_REWARD = RewardWeights.bounded(sync=1.0, sync_scale=0.2)


def _register_formation_tasks() -> None:
    from .procedural import FormationRanges, formation_seeds

    note = ("the paper's shapes driving at 0.4 m/s; 1-3 events (held back, weak wheel, kick, frozen) on random "
            "robots from t = 3 s")  # fmt: skip
    settings: dict[str, Any] = {"reward": FORMATION_REWARD, **_RESET_NOISE}
    events = {**settings, "events": FORMATION_EVENTS}
    generalisation = {"events": FORMATION_GENERALISATION_EVENTS}
    for interface, dt in (("torque", 0.005), ("velocity", 0.05)):
        short = "vel" if interface == "velocity" else "torque"
        register_task(
            TaskSpec(
                name=f"formation-{short}-{_ms(dt)}",
                version=0,
                scenario="disturbed",
                action_interface=interface,
                control_dt=dt,
                description=note,
                settings=settings,
                metric=FORMATION_METRIC,
                generalisation_settings=generalisation,
            )
        )
    register_task(
        TaskSpec(
            name="formation-procedural-vel-50ms",
            version=0,
            scenario="paper",
            action_interface="velocity",
            control_dt=0.05,
            description="drawn formations (as procedural-vel-50ms) with the formation tasks' events",
            settings=events,
            metric=FORMATION_METRIC,
            generalisation_settings=generalisation,
            formations=FormationRanges(n_robots=(4, 4)),
            train_formations=formation_seeds("train", 16),
            validation_formations=formation_seeds("validation", 32)[16:],
            test_formations=formation_seeds("test", 64)[32:],
        )
    )


_register_suite()
_register_formation_tasks()


def task_table() -> str:
    """The Markdown table of the registered tasks (every version), as in ``docs/tasks.md``."""
    rows = [
        "| id | scenario | actions | control step | robots | horizon | test / validation episodes | ranked on | "
        "what it tests |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for tid in task_ids(latest_only=False):
        t = make_task(tid)
        c = t.config
        rows.append(
            f"| `{tid}` | `{t.spec.scenario}` | {c.action_interface} | {c.control_dt * 1000:g} ms "
            f"({c.frame_skip} × {c.dt * 1000:g} ms) | {c.n_robots} | {c.horizon:g} s ({c.max_steps} steps) | "
            f"{len(t.test_seeds)} / {len(t.validation_seeds)} | {t.metric.describe()} | {t.spec.description} |"
        )
    return "\n".join(rows)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m sync_formation_env.tasks``: print :func:`task_table`."""
    import argparse

    from ._cli import DefaultsHelpFormatter

    p = argparse.ArgumentParser(
        prog="python -m sync_formation_env.tasks",
        description="Print the Markdown table of the task suite (as in docs/tasks.md).",
        formatter_class=DefaultsHelpFormatter,
    )
    p.parse_args(argv)
    print(task_table())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
