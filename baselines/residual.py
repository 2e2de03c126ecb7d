"""Deprecated: moved to :mod:`training.residual` and :mod:`training.model_policy`, forwarded until 0.2
(:mod:`baselines._forwarders`)."""

from ._forwarders import forward

forward(globals())
