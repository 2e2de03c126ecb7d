"""Disturbance events drawn per episode: one robot is held back, loses a wheel, is kicked or freezes, and its
neighbours must react.

An :class:`EventSpec` declares a *family* of events; at every reset each environment draws from its own
episode generator (so the draw is reproducible from the episode seed, and disjoint seed sets give disjoint
draws) between ``count[0]`` and ``count[1]`` events, each on a robot chosen uniformly, at a start time
uniform in ``window``, of a kind chosen by the families' weights, with a magnitude and a duration uniform in
that kind's ranges:

| ``kind`` (code) | ``magnitude`` | what the robot feels while the event lasts |
|---|---|---|
| ``"held_back"`` (1) | drag ``D`` [N] | a body-frame force ``−D·tanh(v / 0.1 m/s)`` along its heading: it is held back whichever way it drives |
| ``"wheel_fault"`` (2) | factor ``k`` in ``[0, 1)`` | one wheel (drawn) can give at most ``k·τ_max``: a weak (``k > 0``) or stalled (``k = 0``) drive |
| ``"kick"`` (3) | impulse ``J`` [N·s] | during one physics step, a blow ``J`` at a drawn body-frame angle ``α``, struck ``lever`` metres ahead of the axle: ``J cos α`` changes the forward momentum, the lateral part ``J sin α`` is taken by the wheels' grip (or skids the robot, with ``slip``) and turns it by ``lever·J sin α`` |
| ``"frozen"`` (4) | unused | the robot ignores its commands: both drives give zero torque, so it coasts (``v``, ``ω`` held, there is no rolling friction) |

Every event acts at the wheels or on the body, at the physics step (5 ms), so it is the same physical event
whatever the action interface or control step: a velocity task and its 5 ms torque reference (where the
analytic laws run) face the same drawn events. A kick's duration is one physics step whatever is drawn.

The drawn events of environment ``b`` are :meth:`EventOption.table` rows ``(kind code, robot, start [s],
end [s], magnitude, detail)`` (``detail``: the wheel, 0 right / 1 left, of a fault; the angle ``α`` [rad] of a
kick); the environments report each robot's own events in ``info["events"]`` and the code of the event acting
on it in ``info["event"]`` (:mod:`sync_formation_env.info`); :func:`events_of` gives them from an engine.

Configuration: ``EnvConfig(events=EventSpec(families=(EventFamily("held_back", (100, 200), (1, 2)), ...)))``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ._validate import is_real
from .disturbances import equivalent_wheel_torque
from .dynamics import V
from .options import EngineOption, PhysicsStep

if TYPE_CHECKING:  # pragma: no cover - typing only
    from .config import EnvConfig
    from .engine import Engine

__all__ = [
    "EVENT_KINDS", "EVENT_CODES", "EVENT_COLUMNS", "MAX_EVENTS", "EventFamily", "EventSpec", "EventOption",
    "active_events", "describe_events", "events_of",
]  # fmt: skip

#: the event kinds, in the order of their codes (1, 2, 3, 4; 0 is "no event")
EVENT_KINDS = ("held_back", "wheel_fault", "kick", "frozen")
#: kind -> the code reported in ``info["event"]`` and in the first column of a drawn event
EVENT_CODES = {k: i + 1 for i, k in enumerate(EVENT_KINDS)}
#: the columns of a drawn event (:meth:`EventOption.table`, ``info["events"]``)
EVENT_COLUMNS = ("kind", "robot", "start", "end", "magnitude", "detail")
#: the most events an episode can draw (``count[1] <= MAX_EVENTS``): the fixed row count of ``info["events"]``
MAX_EVENTS = 3
_DRAG_SPEED = 0.1  # [m/s]: the held-back drag's tanh scale (full drag above ~0.2 m/s, smooth through v = 0)


def _range(name: str, value: object, lo: float, hi: float, unit: str) -> tuple[float, float]:
    """``value`` as a pair ``(a, b)`` with ``lo <= a <= b <= hi`` (finite), or a ``ValueError`` naming it."""
    try:
        a, b = value  # type: ignore[misc]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (low, high){unit}, got {value!r}") from None
    if not (is_real(a) and is_real(b)) or not (math.isfinite(a) and math.isfinite(b)):
        raise ValueError(f"{name} must be a pair of finite numbers{unit}, got {value!r}")
    if not lo <= a <= b <= hi:
        raise ValueError(f"{name} must satisfy {lo:g} <= low <= high <= {hi:g}{unit}, got {value!r}")
    return float(a), float(b)


@dataclass(frozen=True)
class EventFamily:
    """One kind of event and the ranges its draws come from.

    :param kind: one of :data:`EVENT_KINDS`.
    :param magnitude: ``(low, high)``: drag [N] (held back, 0 … 5000), torque-limit factor (wheel fault,
        0 … 0.999), impulse [N·s] (kick, 0 … 500); ignored for ``"frozen"``.
    :param duration: ``(low, high)`` [s], 0.005 … 10 (a kick always lasts one physics step).
    :param weight: relative probability of this family among the spec's (> 0).
    """

    kind: str
    magnitude: tuple[float, float] = (0.0, 0.0)
    duration: tuple[float, float] = (0.5, 1.5)
    weight: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in EVENT_KINDS:
            raise ValueError(f"EventFamily.kind must be one of {EVENT_KINDS}, got {self.kind!r}")
        hi = {"held_back": 5000.0, "wheel_fault": 0.999, "kick": 500.0, "frozen": math.inf}[self.kind]
        unit = {"held_back": " [N]", "wheel_fault": " (a factor on τ_max)", "kick": " [N·s]", "frozen": ""}[self.kind]
        mag = (0.0, 0.0) if self.kind == "frozen" else _range(f"{self.kind} magnitude", self.magnitude, 0.0, hi, unit)
        object.__setattr__(self, "magnitude", mag)
        object.__setattr__(self, "duration", _range(f"{self.kind} duration", self.duration, 0.005, 10.0, " [s]"))
        if not is_real(self.weight) or not (0 < self.weight < math.inf):
            raise ValueError(f"EventFamily.weight must be a finite number > 0, got {self.weight!r}")


@dataclass(frozen=True)
class EventSpec:
    """The disturbance events of an environment (none by default).

    :param families: the kinds of event that can be drawn (empty: off).
    :param count: ``(low, high)``: each episode draws between ``low`` and ``high`` events, ``1 <= low <= high <=``
        :data:`MAX_EVENTS`.
    :param window: ``(low, high)`` [s]: the interval the start times are drawn from (``0 <= low <= high``; an
        event that would start after the episode's horizon never acts).
    :param lever: how far ahead of the axle a kick strikes [m] (>= 0): the lateral blow's yaw arm.
    """

    families: tuple[EventFamily, ...] = ()
    count: tuple[int, int] = (1, 3)
    window: tuple[float, float] = (3.0, 7.0)
    lever: float = 0.5

    def __post_init__(self) -> None:
        if isinstance(self.families, EventFamily) or not isinstance(self.families, (tuple, list)):
            raise ValueError(f"events.families must be a tuple of EventFamily, got {self.families!r}")
        for k, f in enumerate(self.families):
            if not isinstance(f, EventFamily):
                raise ValueError(f"events.families[{k}] must be an EventFamily, got {type(f).__name__}")
        object.__setattr__(self, "families", tuple(self.families))
        try:
            lo, hi = self.count
        except (TypeError, ValueError):
            raise ValueError(f"events.count must be a pair (low, high) of integers, got {self.count!r}") from None
        ints = all(isinstance(x, (int, np.integer)) and not isinstance(x, bool) for x in (lo, hi))
        if not ints or not 1 <= lo <= hi <= MAX_EVENTS:
            raise ValueError(f"events.count must be integers with 1 <= low <= high <= {MAX_EVENTS}, got {self.count!r}")
        object.__setattr__(self, "count", (int(lo), int(hi)))
        object.__setattr__(self, "window", _range("events.window", self.window, 0.0, math.inf, " [s]"))
        if not is_real(self.lever) or not (0 <= self.lever < math.inf):
            raise ValueError(f"events.lever must be a finite number >= 0 [m], got {self.lever!r}")

    @property
    def enabled(self) -> bool:
        """Whether any event can be drawn."""
        return bool(self.families)

    @property
    def kinds(self) -> tuple[str, ...]:
        """The kinds this spec can draw."""
        return tuple(dict.fromkeys(f.kind for f in self.families))

    def check_config(self, config: EnvConfig) -> None:
        """A wheel fault needs a finite ``torque_limit``. (An event drawn to start after the horizon never acts: a
        shortened episode of a scenario with events is valid.)

        :param config: the environment settings.
        """
        if not self.enabled:
            return
        if "wheel_fault" in self.kinds and not math.isfinite(config.torque_limit):
            raise ValueError("a wheel_fault event scales torque_limit, which must then be finite")

    def draw(self, rng: np.random.Generator, n_robots: int) -> np.ndarray:
        """One episode's events from ``rng``: ``(MAX_EVENTS, 6)`` rows of :data:`EVENT_COLUMNS` sorted by start,
        unused rows all zero (kind 0).

        :param rng: the episode's generator.
        :param n_robots: ``N``.
        """
        out = np.zeros((MAX_EVENTS, len(EVENT_COLUMNS)))
        if not self.enabled:
            return out
        w = np.array([f.weight for f in self.families])
        k = int(rng.integers(self.count[0], self.count[1] + 1))
        fam = rng.choice(len(self.families), size=k, p=w / w.sum())
        u = rng.random((k, 5))  # robot, start, duration, magnitude, detail: one block, a fixed number of draws
        for j in range(k):
            f = self.families[int(fam[j])]
            start = self.window[0] + u[j, 1] * (self.window[1] - self.window[0])
            duration = f.duration[0] + u[j, 2] * (f.duration[1] - f.duration[0])
            magnitude = f.magnitude[0] + u[j, 3] * (f.magnitude[1] - f.magnitude[0])
            detail = float(u[j, 4] >= 0.5) if f.kind == "wheel_fault" else 2 * math.pi * u[j, 4]
            detail = detail if f.kind in ("wheel_fault", "kick") else 0.0
            robot = min(int(u[j, 0] * n_robots), n_robots - 1)
            end = start if f.kind == "kick" else start + duration  # a kick: one physics step from its start
            out[j] = (EVENT_CODES[f.kind], robot, start, end, magnitude, detail)
        order = np.argsort(out[:k, 2], kind="stable")
        out[:k] = out[:k][order]
        return out

    def make_option(self, config: EnvConfig, batch_size: int) -> EventOption | None:
        """The engine option (``None`` when no family is declared).

        :param config: the environment settings.
        :param batch_size: ``B``.
        """
        return EventOption(self, batch_size, config.n_robots, config.torque_limit, config.dt) if self.enabled else None


class EventOption(EngineOption):
    """The drawn events inside the engine: drawn at reset from each environment's generator, applied at every
    physics step (wheel limits first, then the drag and the kick as forces on the body).

    :param spec: the event family.
    :param batch_size: ``B``.
    :param n_robots: ``N``.
    :param torque_limit: ``τ_max`` [N·m] that a wheel fault scales.
    :param dt: the physics step [s] (a kick acts during the one that starts at or after its start).
    """

    def __init__(self, spec: EventSpec, batch_size: int, n_robots: int, torque_limit: float, dt: float) -> None:
        super().__init__(batch_size, n_robots)
        self.spec = spec
        self.torque_limit = float(torque_limit)
        self.dt = float(dt)
        self._table = np.zeros((batch_size, MAX_EVENTS, len(EVENT_COLUMNS)))
        # the table's integer columns and each kick's physics step, derived once per draw (not every physics step)
        self._kind = np.zeros((batch_size, MAX_EVENTS), dtype=np.int64)
        self._robot = np.zeros((batch_size, MAX_EVENTS), dtype=np.int64)
        self._kick_step = np.zeros((batch_size, MAX_EVENTS))
        self._lateral: np.ndarray | None = None

    def draw(self, ids: np.ndarray, rngs: Sequence[np.random.Generator]) -> None:
        """Draw the events of the environments ``ids``, one episode each, from their generators."""
        for k, i in enumerate(ids):
            self._table[i] = self.spec.draw(rngs[k], self.n_robots)
        self._kind[ids] = self._table[ids, :, 0].astype(np.int64)
        self._robot[ids] = self._table[ids, :, 1].astype(np.int64)
        self._kick_step[ids] = np.ceil(self._table[ids, :, 2] / self.dt - 1e-9)

    def table(self) -> np.ndarray:
        """The drawn events ``(B, MAX_EVENTS, 6)`` (a copy; columns :data:`EVENT_COLUMNS`, kind 0: no event)."""
        return self._table.copy()

    def forces(self, step: PhysicsStep) -> None:
        t = step.time[:, None]  # (B, 1)
        tab, kind, robot = self._table, self._kind, self._robot
        start, end, mag, detail = tab[..., 2], tab[..., 3], tab[..., 4], tab[..., 5]
        kick = (kind == EVENT_CODES["kick"]) & (np.rint(t / step.dt) == self._kick_step)
        on = (kind != 0) & (t >= start - 1e-9 * step.dt) & (t < end - 1e-9 * step.dt)
        on = np.where(kind == EVENT_CODES["kick"], kick, on)
        if not on.any():
            self._lateral = None
            return
        B, N = self.batch_size, self.n_robots
        drag = np.zeros((B, N))
        limit = np.full((B, N, 2), np.inf)
        f_long, f_lat = np.zeros((B, N)), np.zeros((B, N))
        for j in range(MAX_EVENTS):
            sel = np.flatnonzero(on[:, j])
            if sel.size == 0:
                continue
            r, c = robot[sel, j], kind[sel, j]
            held = c == EVENT_CODES["held_back"]
            drag[sel[held], r[held]] += mag[sel[held], j]
            fault = c == EVENT_CODES["wheel_fault"]
            wheel = detail[sel[fault], j].astype(np.int64)
            limit[sel[fault], r[fault], wheel] = np.minimum(
                limit[sel[fault], r[fault], wheel], mag[sel[fault], j] * self.torque_limit
            )
            frozen = c == EVENT_CODES["frozen"]
            limit[sel[frozen], r[frozen], :] = 0.0
            hit = c == EVENT_CODES["kick"]
            impulse, alpha = mag[sel[hit], j] / step.dt, detail[sel[hit], j]
            f_long[sel[hit], r[hit]] += impulse * np.cos(alpha)
            f_lat[sel[hit], r[hit]] += impulse * np.sin(alpha)
        limited = np.clip(step.torque, -limit, limit)
        step.total = step.total + (limited - step.torque)
        step.torque = limited
        v = step.state[..., V]
        f_long = f_long - drag * np.tanh(v / _DRAG_SPEED)
        step.add_wheel_torque(equivalent_wheel_torque(f_long, self.spec.lever * f_lat, step.params))
        step.add_lateral_force(f_lat)
        self._lateral = f_lat

    def finish(self, step: PhysicsStep, lagrange: np.ndarray) -> None:
        if self._lateral is not None:  # the constraint takes a kick's lateral blow: λ1 = m v ω − F·n
            lagrange[..., 0] -= self._lateral


def active_events(table: np.ndarray, time: np.ndarray, control_dt: float, n_robots: int) -> np.ndarray:
    """``(B, N)`` int: the code of the event that acted on each robot during the control step that ended at
    ``time`` ``(B,)`` (0: none; of two at once, the later-listed one).

    :param table: the drawn events ``(B, MAX_EVENTS, 6)``.
    :param time: the environments' times [s] (the end of the latest step; at a reset, 0).
    :param control_dt: the control step [s].
    :param n_robots: ``N``.
    """
    B = table.shape[0]
    out = np.zeros((B, n_robots), dtype=np.int64)
    t = np.asarray(time, dtype=float)[:, None]
    kind = table[..., 0].astype(np.int64)
    tol = 1e-9 * control_dt
    start, end = table[..., 2], table[..., 3]
    during = (start < t - tol) & (end > t - control_dt + tol)
    struck = (start < t - tol) & (start >= t - control_dt - tol)  # a kick: its physics step lies in this step
    on = (kind != 0) & (t > 0) & np.where(kind == EVENT_CODES["kick"], struck, during)
    for j in range(table.shape[1]):
        sel = np.flatnonzero(on[:, j])
        out[sel, table[sel, j, 1].astype(np.int64)] = kind[sel, j]
    return out


def describe_events(table: np.ndarray) -> list[dict[str, float | int | str]]:
    """The drawn events of one episode (``(MAX_EVENTS, 6)``) as JSON-ready dicts, the unused rows left out:
    ``kind`` (its name), ``robot``, ``start`` and ``end`` [s], ``magnitude``, and ``wheel`` (a fault) or ``angle``
    [rad] (a kick)."""
    out: list[dict[str, float | int | str]] = []
    for code, robot, start, end, magnitude, detail in np.asarray(table, dtype=float):
        if code == 0:
            continue
        kind = EVENT_KINDS[int(code) - 1]
        row: dict[str, float | int | str] = {"kind": kind, "robot": int(robot), "start": float(start),
                                             "end": float(end), "magnitude": float(magnitude)}  # fmt: skip
        if kind == "wheel_fault":
            row["wheel"] = int(detail)
        elif kind == "kick":
            row["angle"] = float(detail)
        out.append(row)
    return out


def events_of(engine: Engine) -> np.ndarray:
    """The drawn events ``(B, MAX_EVENTS, 6)`` of ``engine``'s current episodes (all zero without events).

    :param engine: a reset engine.
    """
    for o in engine.options:
        if isinstance(o, EventOption):
            return o.table()
    return np.zeros((engine.batch_size, MAX_EVENTS, len(EVENT_COLUMNS)))

