"""Evaluation of policies on sync_formation_env: rollouts, metrics, the evaluation scripts and the policy registry.

* :mod:`evaluation.registry` — :func:`load_policy`: any policy by name (the analytic laws of
  :mod:`baselines`) or by model file, whose loaders are plug-ins (trained models load through
  ``training``, which this package never imports);
* :mod:`evaluation.rollout` — batched episodes of a policy (:func:`~evaluation.rollout.run_episodes`);
* :mod:`evaluation.metrics` — per-episode metrics and their summaries;
* :mod:`evaluation.evaluate` — ``python -m evaluation.evaluate``: policies on scenarios over seeds;
* :mod:`evaluation.task_eval` — ``python -m evaluation.task_eval``: a policy on a task's episodes;
* :mod:`evaluation.figures`, :mod:`evaluation.sync_study`, :mod:`evaluation.oracle` — the paper's figures,
  the synchronisation study, and the open-loop optimum with full knowledge.
"""

from sync_formation_env.companions import check_companion as _check_companion

#: marks this package as the sync-formation-env one (:mod:`sync_formation_env.companions`)
__distribution__ = "sync-formation-env"

_check_companion("baselines")  # evaluation imports baselines: fail here, clearly, if another package shadows it

from .registry import POLICY_LOADERS, load_policy, model_suffixes, register_policy_loader  # noqa: E402

__all__ = ["load_policy", "register_policy_loader", "model_suffixes", "POLICY_LOADERS"]
