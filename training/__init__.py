"""RL training: one subpackage per learner family, the shared parts at the top.

* :mod:`training.sb3` — PPO and SAC on stable-baselines3, residual or from scratch (extra ``train``);
* :mod:`training.mappo` — MAPPO on TorchRL (extra ``marl``);
* the top level — :mod:`training.config` (``TrainConfig``), :mod:`training.train` (one run of either family,
  ``python -m training.train``), the leaderboard (:mod:`training.leaderboard`; its learners and grids as data in
  ``training/conf/``), :mod:`training.experiment`, Ray Tune (:mod:`training.tune_runner`) and
  :mod:`training.rllib_example`.
"""

from sync_formation_env.companions import check_companion as _check_companion

#: marks this package as the sync-formation-env one (:mod:`sync_formation_env.companions`)
__distribution__ = "sync-formation-env"

for _name in ("baselines", "evaluation"):  # training imports both: fail here, clearly, if another package shadows one
    _check_companion(_name)
