"""PPO and SAC on stable-baselines3 (the ``train`` extra), residual or from scratch, one policy shared by all robots.

* :mod:`training.sb3.train` — the trainer (run through :func:`training.train.train`, ``python -m training.train``);
* :mod:`training.sb3.vec_env` — the SB3 ``VecEnv`` over the batched engine, with the reward wrappers;
* :mod:`training.sb3.residual`, :mod:`training.sb3.residual_env` — the residual composition and its environment;
* :mod:`training.sb3.mirror_policy`, :mod:`training.sb3.bound_policy` — the mirror-averaged and bounds-loss policies;
* :mod:`training.sb3.model_policy` — a trained ``.zip`` as a policy (the ``zip`` plug-in of :mod:`evaluation.registry`);
* :mod:`training.sb3.initial_policy` — the untrained policy's return (``python -m training.sb3.initial_policy``).

Importing this package imports none of them (nor torch). It never imports :mod:`training.mappo`.
"""
