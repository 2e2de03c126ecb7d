"""Residual-RL training on stable-baselines3 (optional extra ``train``)."""

from sync_formation_env.companions import check_companion as _check_companion

#: marks this package as the sync-formation-env one (:mod:`sync_formation_env.companions`)
__distribution__ = "sync-formation-env"

_check_companion("baselines")  # training imports baselines: fail here, clearly, if another package shadows it
