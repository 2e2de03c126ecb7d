"""Small validation helpers shared by the configuration dataclasses (messages name the setting)."""

from __future__ import annotations

import math

__all__ = ["check_range_pair", "check_nonneg", "check_positive", "check_int_nonneg", "check_probability"]


def _is_real(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def check_nonneg(name: str, value: object) -> None:
    """``value`` must be a finite real number >= 0."""
    if not (_is_real(value) and math.isfinite(value) and value >= 0):  # type: ignore[arg-type]
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")


def check_positive(name: str, value: object) -> None:
    """``value`` must be a finite real number > 0."""
    if not (_is_real(value) and math.isfinite(value) and value > 0):  # type: ignore[arg-type]
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")


def check_int_nonneg(name: str, value: object, upper: int) -> None:
    """``value`` must be an integer in ``[0, upper]``."""
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= upper:
        raise ValueError(f"{name} must be an integer in [0, {upper}], got {value!r}")


def check_probability(name: str, value: object) -> None:
    """``value`` must be a real number in ``[0, 1)``."""
    if not (_is_real(value) and 0.0 <= value < 1.0):  # type: ignore[operator]
        raise ValueError(f"{name} must be a probability in [0, 1), got {value!r}")


def check_range_pair(name: str, value: object, lo: float, hi: float) -> tuple[float, float]:
    """``value`` must be a pair ``(low, high)`` with ``lo <= low <= high <= hi``; returns it as floats."""
    try:
        low, high = (float(v) for v in value)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (low, high), got {value!r}") from None
    if not (math.isfinite(low) and math.isfinite(high) and lo <= low <= high <= hi):
        raise ValueError(f"{name} must satisfy {lo} <= low <= high <= {hi}, got {value!r}")
    return (low, high)
