"""Residual-RL training on stable-baselines3 (optional extra ``train``)."""
