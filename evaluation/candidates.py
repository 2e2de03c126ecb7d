"""The named analytic laws a task's best law is chosen among, defined once (the leaderboard and
``evaluation.law_choice`` both use it)."""

from __future__ import annotations

from collections.abc import Sequence

from baselines import POLICY_NAMES, VELOCITY_POLICY_NAMES
from sync_formation_env.tasks import make_task

__all__ = ["TORQUE_LAWS", "shown_laws", "analytic_candidates"]

#: the torque laws shown on every task's table
TORQUE_LAWS = ("zero", "synchronous", "uncoupled")


def shown_laws(task_id: str) -> list[str]:
    """The laws shown on every task: :data:`TORQUE_LAWS`, plus the velocity laws on a velocity task."""
    laws = list(TORQUE_LAWS)
    if make_task(task_id).config.action_interface == "velocity":
        laws += list(VELOCITY_POLICY_NAMES)
    return laws


def analytic_candidates(task_id: str, variants: Sequence[str] | None = None) -> list[str]:
    """Every named analytic law that may be a task's best: the shown laws, each realisation × gain
    variant of the synchronous and uncoupled laws and the velocity-level cascade laws
    (``baselines.POLICY_NAMES``, without ``random``).

    :param variants: only these variants beside the shown laws (``None``: every one), e.g. for a quick run.
    """
    laws = shown_laws(task_id)
    every = [n for n in POLICY_NAMES if n not in laws and n != "random" and n not in VELOCITY_POLICY_NAMES]
    if variants is None:
        return laws + every
    unknown = [v for v in variants if v not in every]
    if unknown:
        raise ValueError(f"unknown law variant(s) {unknown}; variants: {', '.join(every)}")
    return laws + [n for n in every if n in variants]
