"""Deprecated: moved to :mod:`evaluation.evaluate`, forwarded until 0.2 (:mod:`baselines._forwarders`)."""

from ._forwarders import forward

forward(globals())
