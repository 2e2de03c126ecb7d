"""Residual-RL training on stable-baselines3 (optional extra ``train``)."""

from sync_formation_env.companions import check_companion as _check_companion

#: marks this package as the sync-formation-env one (:mod:`sync_formation_env.companions`)
__distribution__ = "sync-formation-env"

for _name in ("baselines", "evaluation"):  # training imports both: fail here, clearly, if another package shadows one
    _check_companion(_name)
