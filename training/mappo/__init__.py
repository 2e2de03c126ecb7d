"""MAPPO on TorchRL (the ``marl`` extra): a shared actor on each robot's observation, a centralised critic on the
global state.

* :mod:`training.mappo.train` — the trainer (:class:`~training.mappo.train.MappoConfig`, ``python -m training.mappo``);
* :mod:`training.mappo.env` — the TorchRL environment over the task's batched engine;
* :mod:`training.mappo.policy` — the networks and the loader of ``*.mappo`` files (the ``mappo`` plug-in of
  :mod:`evaluation.registry`);
* :mod:`training.mappo.run` — MAPPO as a run of :func:`training.train.train` (the leaderboard, Ray Tune);
* :mod:`training.mappo.results` — a task's MAPPO runs evaluated into one result file.

Importing this package imports none of them (nor torch): the leaderboard reads the policy file's suffix from
:mod:`training.mappo.policy` without the ``marl`` extra. It never imports :mod:`training.sb3`.
"""
