"""Deprecated: moved to :mod:`evaluation.task_eval`, forwarded until 0.2 (:mod:`baselines._forwarders`)."""

from ._forwarders import forward

forward(globals())
