"""The validation helpers of the environment package, one place for all of them (messages name the setting).

A Python ``bool`` is an ``int``, but never a valid number here: every helper rejects ``True``/``False``
where it expects a number, with a message that says so.
"""

from __future__ import annotations

import math

__all__ = [
    "is_real", "check_real", "check_finite", "check_range_pair", "check_nonneg", "check_positive",
    "check_positive_or_inf", "check_int_at_least", "check_int_nonneg", "check_probability",
]  # fmt: skip


def is_real(value: object) -> bool:
    """Whether ``value`` is a real number (``int`` or ``float``, not ``bool``).

    :param value: the value to test.
    """
    return isinstance(value, (int, float)) and not isinstance(value, bool)


_is_real = is_real


def check_real(name: str, value: object) -> None:
    """``value`` must be a real number (``inf`` allowed, not NaN, not a ``bool``).

    :param name: the setting, as the message names it.
    :param value: its value.
    """
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a number, got the bool {value!r}")
    if not is_real(value) or math.isnan(value):  # type: ignore[arg-type]
        raise ValueError(f"{name} must be a number, got {value!r}")


def check_finite(name: str, value: object, what: str = "a finite number") -> None:
    """``value`` must be a finite real number.

    :param name: the setting, as the message names it.
    :param value: its value.
    :param what: how the message describes what is expected.
    """
    if not (is_real(value) and math.isfinite(value)):  # type: ignore[arg-type]
        raise ValueError(f"{name} must be {what}, got {value!r}")


def check_positive_or_inf(name: str, value: object, unit: str = "") -> None:
    """``value`` must be a real number > 0; ``inf`` is allowed (it switches a bound off).

    :param name: the setting, as the message names it.
    :param value: its value.
    :param unit: the unit shown in the message.
    """
    if not (is_real(value) and value > 0) or math.isnan(value):  # type: ignore[operator, arg-type]
        raise ValueError(f"{name} must be > 0{' ' + unit if unit else ''} (inf allowed), got {value!r}")


def check_int_at_least(name: str, value: object, lower: int) -> None:
    """``value`` must be an integer (not a ``bool``) >= ``lower``.

    :param name: the setting, as the message names it.
    :param value: its value.
    :param lower: the smallest allowed value.
    """
    if isinstance(value, bool) or not isinstance(value, int) or value < lower:
        raise ValueError(f"{name} must be an integer >= {lower}, got {value!r}")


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
