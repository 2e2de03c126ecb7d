"""The leaderboard's learners and grids: what :mod:`training.leaderboard` trains, on which tasks, for how long.

:data:`LEARNERS` are the reference learners (their hyper-parameters are documented in docs/leaderboard.md),
:class:`Cell` is one learner on one task with its training seeds and budget, and :data:`GRIDS` names the
grids of cells that ``python -m training.leaderboard --grid`` runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from baselines import POLICY_NAMES, VELOCITY_POLICY_NAMES
from sync_formation_env.tasks import make_task, task_ids

__all__ = ["Learner", "LEARNERS", "Cell", "GRIDS"]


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


# the earlier IPPO settings, kept as the `ippo_e5` learner for the rows measured with them; `ippo` keeps them on
# torque tasks
_IPPO_E5 = Learner(
    "ippo_e5",
    "the earlier IPPO settings: 32 environments in phase, rollouts of 128 steps (256 at 5 ms), 5 epochs",
    {
        "algo": "ppo",
        "mode": "scratch",
        "num_envs": 32,
        "batch_size": 4096,
        "n_steps": 128,
        "n_epochs": 5,
        "learning_rate": 3e-4,
        "net_arch": [64, 64],
    },
    per_interface={"velocity": {"log_std_init": -1.0}, "torque": {"log_std_init": -1.0, "n_steps": 256}},
    exploration_hold_s={"torque": 0.05},
    superseded=True,
)

#: the learners; hyper-parameters documented in docs/leaderboard.md
LEARNERS: dict[str, Learner] = {
    "ippo": Learner(
        "ippo",
        "PPO from scratch, one policy shared by every robot (independent learners, parameter sharing; SB3)",
        # 128 environments whose first episodes are cut at random steps (stagger_starts), so that rollouts of 32
        # steps (1.6 s of a 10 s episode at 50 ms) see every phase of the episode; without the stagger every
        # environment is in the same phase and the same rollouts stalled at ~0.9 m (docs/leaderboard.md, the
        # probes). 5 epochs: 2 epochs reach the 40 k robot-steps/s target but did not learn in the same time.
        # The learning rate decays linearly to 0 over the budget, so a cell's budget must fit its time cap.
        {
            "algo": "ppo",
            "mode": "scratch",
            "num_envs": 128,
            "batch_size": 4096,
            "n_steps": 32,
            "n_epochs": 5,
            "learning_rate": 3e-4,
            "net_arch": [64, 64],
            "stagger_starts": True,
            "learning_rate_schedule": "linear",
        },
        # exploration scaled to the plant: σ = 0.37 of the limits on both interfaces; on torques the noise is
        # held 50 ms (gSDE), since the plant integrates a torque twice and averages i.i.d. 5 ms draws away
        # (docs/tasks.md, the probes). Torque tasks keep the earlier settings (`ippo_e5`): probed on torques, the
        # staggered short rollouts, the annealed learning rate and a held action all did worse
        # (docs/leaderboard.md, "IPPO on torques every 5 ms").
        per_interface={
            "velocity": {"log_std_init": -1.0},
            "torque": {
                **_IPPO_E5.settings,
                **_IPPO_E5.per_interface["torque"],
                "stagger_starts": False,
                "learning_rate_schedule": "constant",
            },
        },
        exploration_hold_s={"torque": 0.05},
    ),
    "ippo_e5": _IPPO_E5,
    "residual": Learner(
        "residual",
        "PPO residual over the task's best torque law (zero-initialised, held 10 control steps; SB3)",
        # a learner step spans 10 robot-steps, so rollouts are short (32 learner steps of 64 slots per update,
        # 10 epochs) to update as often per robot-step as IPPO; alpha = 0.5: the residual may move each wheel
        # torque by up to half the limit (the best law leaves the torque unsaturated while its error peaks)
        {
            "algo": "ppo",
            "mode": "residual",
            "num_envs": 16,
            "batch_size": 2048,
            "n_steps": 32,
            "n_epochs": 10,
            "learning_rate": 3e-4,
            "net_arch": [64, 64],
            "log_std_init": -1.0,
            "residual_hold": 10,
            "alpha": 0.5,
        },
        interfaces=("torque",),
    ),
}
# MAPPO (TorchRL; the `marl` extra): the settings of docs/mappo.md's runs — 64 environments, rollouts of 200
# steps, 10 epochs over minibatches of 1600 environment-steps, lr 3e-4, 64-64 tanh actor and critic (the
# critic on the global state), γ and λ from the look-ahead in seconds as for every learner
LEARNERS["mappo"] = Learner(
    "mappo",
    "TorchRL MAPPO: a shared actor on each robot's observation, a centralised critic on state() (extra marl)",
    {
        "algo": "mappo",
        "mode": "scratch",
        "num_envs": 64,
        "n_steps": 200,
        "n_epochs": 10,
        "batch_size": 1600,
        "learning_rate": 3e-4,
        "net_arch": [64, 64],
    },
)
# IPPO with the mirror-symmetric policy (training.mirror_policy): the `ippo` velocity settings, actor and critic averaged
# over the robot's heading-reversal symmetry. Velocity tasks only: on torques `ippo` holds its noise with gSDE, whose
# state-dependent noise the averaging does not cover. Probes (paper-vel-50ms-v0, training seeds 10 and 11, validation
# episodes): 0.0504 and 0.0676 m against 0.0683 m for `ippo` on seed 10; the doubled forward pass makes it slower
# (8.8-9.6 M robot-steps in 600 s against 12 M), so its cells budget 9 M, over which the learning rate decays
LEARNERS["ippo_mirror"] = Learner(
    "ippo_mirror",
    "as ippo, the actor and critic averaged over the heading-reversal symmetry (equivariant mean, invariant value)",
    {**LEARNERS["ippo"].settings, **LEARNERS["ippo"].per_interface["velocity"], "mirror_symmetry": True},
    interfaces=("velocity",),
)
# IPPO with the bounds loss on its Gaussian mean (training.bound_policy): the `ippo` velocity settings otherwise. The
# grid's IPPO models keep their yaw-rate mean at 1.3-2.5 times the limit, where every sample is clipped and nothing
# pulls it back, and their robots spin at the limit all episode (docs/leaderboard.md). coef 1, fixed before any run:
# the pull on a mean 0.7 beyond the limit (2·0.7 per sample) is then ~15x the noise on it from the clipped samples
# (about 1/σ/√4096 = 0.09 for σ = 0.18 and minibatches of 4096); inside the limits the loss is zero
# Probe (training seed 10, validation episodes): 0.0685 m against `ippo`'s 0.0683 m, its robots still spinning at the
# limit; no grid cells
LEARNERS["ippo_bound"] = Learner(
    "ippo_bound",
    "as ippo, with the bounds loss keeping the Gaussian's mean inside the action limits (coef 1)",
    {**LEARNERS["ippo"].settings, **LEARNERS["ippo"].per_interface["velocity"], "bound_loss_coef": 1.0},
    interfaces=("velocity",),
)
# MAPPO with its actor averaged over the same symmetry (training.mappo_policy; the critic, on the global state, as it
# is): the `mappo` settings otherwise
LEARNERS["mappo_mirror"] = Learner(
    "mappo_mirror",
    "as mappo, the actor averaged over the heading-reversal symmetry (equivariant Gaussian before the tanh)",
    {**LEARNERS["mappo"].settings, "mirror_symmetry": True},
)
# the mirror-symmetric learners trained on the task's reward plus a potential-based shaping, Φ = −10‖e_i‖ per robot
# (TrainConfig.potential_shaping; Ng et al. 1999: it leaves the ranking of policies by discounted return as it is,
# up to the last state's potential). The bounded reward's ρ(‖e‖, 0.5 m) is flat beyond about 1 m, where two of
# twelve `mappo_mirror` seeds screened (and grid seed 4) stalled about 1.5 m behind their targets for a million
# robot-steps; c = 10 per metre gives the return of closing an error the slope the ρ term's value has near 0.5 m
# (docs/leaderboard.md, "Shaping the start-up"). c was set from that reasoning before any run, not tuned
LEARNERS["mappo_mirror_shaped"] = Learner(
    "mappo_mirror_shaped",
    "as mappo_mirror, trained on the task's reward plus the potential-based shaping c(|e_t| - γ|e_t+1|), c = 10/m",
    {**LEARNERS["mappo_mirror"].settings, "potential_shaping": 10.0},
)
LEARNERS["ippo_mirror_shaped"] = Learner(
    "ippo_mirror_shaped",
    "as ippo_mirror, trained on the task's reward plus the potential-based shaping c(|e_t| - γ|e_t+1|), c = 10/m",
    {**LEARNERS["ippo_mirror"].settings, "potential_shaping": 10.0},
    interfaces=("velocity",),
)
# the residual learner with its learning rate annealed linearly to 0 over the budget: in the constant-rate runs two
# of five seeds on noisy peaked at 3.75-5 M robot-steps and then degraded; one probe (noisy, training seed 1,
# validation episodes) ended at RMS e 0.052 m against 0.061 m at its best constant-rate checkpoint
LEARNERS["residual_annealed"] = Learner(
    "residual_annealed",
    "as residual, the learning rate decayed linearly to 0 over the training budget",
    {**LEARNERS["residual"].settings, "learning_rate_schedule": "linear"},
    interfaces=("torque",),
)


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


#: the tuned uncoupled law: the best torque law of every residual task before the cascade laws existed
TUNED = "uncoupled-heading_velocity-tuned"


def _grid_acceptance() -> list[Cell]:
    m20 = 20_000_000
    cells = [
        # 12 M: the budget over which IPPO's learning rate decays must fit the 10 minutes (two runs on two cores
        # of the machine of docs/leaderboard.md train about 12.5 M in 600 s)
        Cell("paper-vel-50ms-v0", "ippo", tuple(range(5)), 12_000_000, 600.0),
        Cell("paper-torque-5ms-v0", "ippo", tuple(range(5)), m20, 600.0),
        Cell("paper-vel-50ms-v0", "mappo", tuple(range(5)), m20, 600.0),
        # 9 M: what the mirror-symmetric policy trains in the 10 minutes (two runs on two cores)
        Cell("paper-vel-50ms-v0", "ippo_mirror", tuple(range(5)), 9_000_000, 600.0),
        Cell("paper-vel-50ms-v0", "mappo_mirror", tuple(range(5)), m20, 600.0),
    ]
    # the residual learner starts at the law and its learning rate decays over its budget: 10 M robot-steps, in
    # which its five seeds end within 1 mm of each other (docs/leaderboard.md); the wall-clock cap only guards
    # against a hung trial. Every cell of this grid is a cell of `measured` with the same configurations, so
    # the acceptance grid run in the measured grid's folder trains nothing again
    # Their base is each task's best torque law (no `base`: the references decide), as the goal asks; a run's
    # name carries its base, so a changed best law trains new runs rather than reusing those over another law.
    cells += [
        Cell(f"{s}-torque-5ms-v0", "residual_annealed", tuple(range(5)), 10_000_000, 2400.0)
        for s in ("mismatch", "noisy", "slippery")
    ]
    return cells


def _grid_full() -> list[Cell]:
    cells = _grid_acceptance()
    done = {(c.task, c.learner) for c in cells}
    for tid in task_ids():
        iface = make_task(tid).config.action_interface
        for name, learner in LEARNERS.items():
            if iface in learner.interfaces and (tid, name) not in done and not learner.superseded:
                cells.append(Cell(tid, name, (0, 1, 2), 20_000_000, 600.0))
    return cells


def _grid_measured() -> list[Cell]:
    """The grid whose numbers docs/leaderboard.md reports — what two shared cores allowed in eight sittings:
    IPPO on ``paper-vel-50ms`` at 5 seeds × 12 M robot-steps within 10 minutes a seed, and its earlier settings
    (``ippo_e5``) at 5 seeds × 3 M; MAPPO there at 5 seeds × 10 minutes; residual PPO with an annealed learning
    rate over the task's best torque law on ``noisy``, ``mismatch`` and ``slippery`` (5 seeds × 10 M); IPPO on
    ``paper-torque-5ms`` at 5 seeds × 10 minutes (the sixth sitting); residual PPO over the best law since the
    cascade laws joined, on ``noisy`` and ``mismatch`` at 5 seeds × 10 M (the seventh and eighth); the
    same learner and its constant-rate predecessor over ``uncoupled-heading_velocity-default``, the best law
    before the ``tuned`` gains existed (5 / 4 / 2 seeds for the constant rate, 5 for the annealed); ``ippo_e5``
    on the procedural task at 2 seeds × 1.5 M."""
    old = "uncoupled-heading_velocity-default"  # the best torque law of every residual task before `tuned`
    cells = [Cell("paper-vel-50ms-v0", "ippo_e5", tuple(range(5)), 3_000_000, 900.0)]
    cells += [Cell("noisy-torque-5ms-v0", "residual", tuple(range(5)), 10_000_000, 900.0, base=old)]
    # seeds 2-3 of mismatch were added in a later sitting on a busier machine: their wall-clock cap is a guard
    # against a hung trial (2400 s), not a budget — every run of this grid trains 10 M robot-steps
    cells += [Cell("mismatch-torque-5ms-v0", "residual", (0, 1), 10_000_000, 900.0, base=old)]
    cells += [Cell("mismatch-torque-5ms-v0", "residual", (2, 3), 10_000_000, 2400.0, base=old)]
    cells += [Cell("slippery-torque-5ms-v0", "residual", (0, 1), 10_000_000, 900.0, base=old)]
    cells += [Cell("noisy-torque-5ms-v0", "residual_annealed", (0, 1, 2, 3, 4), 10_000_000, 2400.0, base=old)]
    cells += [Cell("slippery-torque-5ms-v0", "residual_annealed", (3,), 10_000_000, 2400.0, base=old)]
    cells += [
        Cell(f"{s}-torque-5ms-v0", "residual_annealed", (k,), 10_000_000, 2400.0, base=old)
        for k in (0, 1, 2, 4)
        for s in ("mismatch", "slippery")
    ]
    cells += [Cell("mismatch-torque-5ms-v0", "residual_annealed", (3,), 10_000_000, 2400.0, base=old)]
    cells += [Cell("procedural-vel-50ms-v0", "ippo_e5", (0, 1), 1_500_000, 900.0)]
    # IPPO with staggered starts and an annealed learning rate: 12 M robot-steps within the acceptance's 10 minutes
    cells += [Cell("paper-vel-50ms-v0", "ippo", tuple(range(5)), 12_000_000, 600.0)]
    # MAPPO (TorchRL) as the acceptance grid has it: 10 minutes a seed
    cells += [Cell("paper-vel-50ms-v0", "mappo", tuple(range(5)), 20_000_000, 600.0)]
    # IPPO on the torque interface as the acceptance grid has it (its torque settings; 10 minutes a seed)
    cells += [Cell("paper-torque-5ms-v0", "ippo", tuple(range(5)), 20_000_000, 600.0)]
    # over `uncoupled-heading_velocity-tuned`, the best torque law of each task when they ran (before the cascade
    # laws), seed by seed: seeds 0-2 in one sitting, 3-4 in the next
    cells += [
        Cell(f"{s}-torque-5ms-v0", "residual_annealed", (k,), 10_000_000, 2400.0, base=TUNED)
        for k in range(5)
        for s in ("noisy", "mismatch", "slippery")
    ]
    # over the task's best torque law since the cascade laws joined (`uncoupled-cascade-scheduled` on `noisy` and
    # `mismatch`; on `slippery` the best is still the tuned law, whose runs are above): seeds 0-2 in the seventh
    # sitting, 3-4 in the eighth
    cells += [
        Cell(f"{s}-torque-5ms-v0", "residual_annealed", (k,), 10_000_000, 2400.0)
        for k in range(5)
        for s in ("noisy", "mismatch")
    ]
    # IPPO with the mirror-symmetric policy (the tenth sitting), as the acceptance grid has it
    cells += [Cell("paper-vel-50ms-v0", "ippo_mirror", tuple(range(5)), 9_000_000, 600.0)]
    # MAPPO with the mirror-averaged actor, as the `mappo` cells (10 minutes a seed): seeds 0-2 through Tune, 3-4 by
    # the grid's own configurations outside it, beside seed 2 and then alone, and taken up by the resumed grid
    cells += [Cell("paper-vel-50ms-v0", "mappo_mirror", tuple(range(5)), 20_000_000, 600.0)]
    return cells


def _grid_budget() -> list[Cell]:
    """The from-scratch learners on ``paper-vel-50ms-v0`` at the 1.5x goal's whole budget: 20 M robot-steps, the
    learning rate (where it decays) over all of them, within 10 minutes a seed — a grid for a CPU on which 20 M
    fit the 10 minutes. On the machine of the `measured` grid they do not (two runs on its two cores train about
    12 M in 600 s), which is why `measured` and `acceptance` budget IPPO 12 M and `ippo_mirror` 9 M; on a faster
    one (docs/leaderboard.md, "The whole budget") `ippo_mirror` trains 20 M in about 8 minutes and `mappo_mirror`
    about 17 M in its 10. Every cell is the learner as it is; its `mappo_mirror` cell is the acceptance
    grid's; `ippo_mirror` has 10 seeds. `ippo` and `mappo` are not in it: one `ippo` probe at 20 M (training seed 10) ended where it was at
    12 M on validation."""
    m20 = 20_000_000
    # ippo_mirror's mean over its first 5 seeds came out at 1.49x with a 95 % interval of 1.29-1.69x: seeds 5-9 were
    # added to narrow it, decided before they ran and reported whatever they gave
    return [Cell("paper-vel-50ms-v0", "ippo_mirror", tuple(range(10)), m20, 600.0),
            Cell("paper-vel-50ms-v0", "mappo_mirror", tuple(range(5)), m20, 600.0)]  # fmt: skip


def _grid_shaping() -> list[Cell]:
    """The mirror-symmetric learners with the potential-based shaping on ``paper-vel-50ms-v0``, as the ``budget``
    grid has their unshaped versions: 20 M robot-steps within 10 minutes a seed, training seeds 0-4."""
    m20 = 20_000_000
    return [Cell("paper-vel-50ms-v0", "mappo_mirror_shaped", tuple(range(5)), m20, 600.0),
            Cell("paper-vel-50ms-v0", "ippo_mirror_shaped", tuple(range(5)), m20, 600.0)]  # fmt: skip


def _grid_procedural() -> list[Cell]:
    """MAPPO with the mirror-averaged actor, with and without the potential-based shaping, on the procedural task
    (formations drawn per episode; test formations never trained on): the `full` grid's cells of these two
    learners there, 3 seeds × 20 M robot-steps within 10 minutes a seed."""
    m20 = 20_000_000
    return [Cell("procedural-vel-50ms-v0", "mappo_mirror_shaped", (0, 1, 2), m20, 600.0),
            Cell("procedural-vel-50ms-v0", "mappo_mirror", (0, 1, 2), m20, 600.0)]  # fmt: skip


def _grid_robust() -> list[Cell]:
    """MAPPO with the mirror-averaged actor and the potential-based shaping, from scratch, on the velocity tasks of
    the robustness scenarios (``mismatch``, ``noisy``, ``slippery``): the `full` grid's cells of that learner there,
    3 seeds × 20 M robot-steps within 10 minutes a seed."""
    m20 = 20_000_000
    return [
        Cell(f"{s}-vel-50ms-v0", "mappo_mirror_shaped", (0, 1, 2), m20, 600.0)
        for s in ("mismatch", "noisy", "slippery")
    ]


def _grid_formation() -> list[Cell]:
    """The formation tasks (drawn disturbance events, ranked on the formation cost): MAPPO (centralised critic) and
    IPPO with the mirror-averaged actor and the potential-based shaping on ``formation-vel-50ms-v0``, and the
    annealed residual learner over the task's best torque law on ``formation-torque-5ms-v0``; 3 seeds each, the
    ``paper-vel`` rows' budget rule (20 M robot-steps within 10 minutes a seed)."""
    m20 = 20_000_000
    return [Cell("formation-vel-50ms-v0", "mappo_mirror_shaped", (0, 1, 2), m20, 600.0),
            Cell("formation-vel-50ms-v0", "ippo_mirror_shaped", (0, 1, 2), m20, 600.0),
            Cell("formation-torque-5ms-v0", "residual_annealed", (0, 1, 2), m20, 600.0)]  # fmt: skip


#: named grids: ``smoke`` (CI, a minute), ``measured`` (the numbers of docs/leaderboard.md, about ten hours
#: on two cores), ``acceptance`` (the rows the benchmark's goals are judged on: 5 seeds, 10 minutes a seed),
#: ``full`` (every task × every learner that fits it), ``budget`` (the from-scratch learners at 20 M robot-steps
#: within 10 minutes, for a CPU where that fits), ``shaping`` (the same with the potential-based shaping),
#: ``procedural`` (MAPPO with and without it on the procedural task), ``robust`` (MAPPO with it on the robustness
#: scenarios' velocity tasks)
GRIDS: dict[str, Any] = {
    # one rollout of the ippo learner (128 environments × 4 robots × 32 steps), so 8 checkpoints, as in a real run
    "smoke": lambda: [Cell("paper-vel-50ms-v0", "ippo", (0, 1), 16_384)],
    "measured": _grid_measured,
    "acceptance": _grid_acceptance,
    "full": _grid_full,
    "budget": _grid_budget,
    "shaping": _grid_shaping,
    "procedural": _grid_procedural,
    "robust": _grid_robust,
    "formation": _grid_formation,
}
