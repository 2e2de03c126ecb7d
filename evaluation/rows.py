"""Leaderboard rows, defined once: the schema the leaderboard (``training.leaderboard``) writes for every law and
learner, and that ``python -m evaluation.task_eval --row`` writes for a user's own policy.

A row is a flat JSON object: ``task``, ``policy``, ``learner``, ``interface``, ``control_dt``, ``n_seeds``,
``n_episodes``, each of :data:`ROW_METRICS` (and on a task with events :data:`EVENT_ROW_METRICS`) with
``<metric>_ci95`` (over episodes for one law or one seed, over training seeds otherwise), and, once compared with
the task's best analytic law, ``best_analytic``, ``ranking_metric`` and the ratios :func:`add_ratios` names.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sync_formation_env.tasks import make_task

from .metrics import t_half_width

__all__ = ["ROW_METRICS", "EVENT_ROW_METRICS", "result_row", "add_ratios"]

#: metrics of a leaderboard row (means over the test episodes, then over training seeds)
ROW_METRICS = ("rms_position_error", "rms_sync_error", "final_position_error", "peak_sync_error", "terminated")
#: the metrics a row of a task with disturbance events has besides (NaN-free on such tasks only)
EVENT_ROW_METRICS = ("formation_cost", "rms_position_error_after_event", "rms_sync_error_after_event",
                     "peak_sync_error_after_event", "recovery_time", "closest_approach", "close_approaches")  # fmt: skip


def result_row(task_id: str, policy: str, learner: str, per_seed: list[dict[str, Any]], **extra: Any) -> dict[str, Any]:
    """One row from the evaluation results (``evaluation.task_eval.evaluate_on_task``) of one law or of each
    training seed of a learner.

    :param learner: ``"analytic"`` for a law; a learner's name; ``"submitted"`` for a user's policy.
    :param per_seed: one result per training seed (one for a law or a single policy).
    :param extra: further row fields (``robot_steps``, ``best_analytic``, ...).
    """
    t = make_task(task_id)
    row: dict[str, Any] = {"task": task_id, "policy": policy, "learner": learner, **extra}
    for m in ROW_METRICS + (EVENT_ROW_METRICS if t.config.events.enabled else ()):
        if len(per_seed) == 1:  # one law or one seed: the interval is over episodes
            row[m] = per_seed[0]["summary"][m]["mean"]
            row[f"{m}_ci95"] = per_seed[0]["summary"][m]["ci95"]
        else:
            x = np.array([r["summary"][m]["mean"] for r in per_seed])
            row[m], row[f"{m}_ci95"] = float(x.mean()), t_half_width(x)
    row.setdefault("interface", per_seed[0]["interface"] if per_seed else t.config.action_interface)
    row.setdefault("control_dt", per_seed[0]["control_dt"] if per_seed else t.config.control_dt)
    row["n_seeds"] = len(per_seed) if learner != "analytic" else 1
    row["n_episodes"] = len(per_seed[0]["seeds"]) if per_seed else 0
    return row


def add_ratios(row: dict[str, Any], metric: str, best_test: dict[str, Any], best_generalisation: dict | None) -> None:
    """Compare ``row`` with the best law's test summary (in place): ``ranking_metric``, ``ratio_to_best_analytic``
    (on the task's metric), ``e_ratio_to_best_analytic``, ``sync_ratio_to_best_analytic`` and, where both have it,
    ``generalisation_ratio_to_best_analytic``.

    :param metric: the task's ranking metric.
    :param best_test: the best law's ``summary`` on the test split.
    :param best_generalisation: its ``summary`` on the generalisation split (``None``: none).
    """
    row["ranking_metric"] = metric
    row["ratio_to_best_analytic"] = row[metric] / best_test[metric]["mean"]
    row["e_ratio_to_best_analytic"] = row["rms_position_error"] / best_test["rms_position_error"]["mean"]
    row["sync_ratio_to_best_analytic"] = row["rms_sync_error"] / best_test["rms_sync_error"]["mean"]
    if "generalisation" in row and best_generalisation is not None:
        row["generalisation_ratio_to_best_analytic"] = row["generalisation"] / best_generalisation[metric]["mean"]
