"""Headless RGB rendering with numpy only (no display, no extra dependency).

The picture is centred on the formation centre: the initial and final shapes in grey, the current
shape in blue, ring links, each robot's desired position (a ring in its colour) and the robot itself
(a disk of radius ``b`` with a black heading bar).
"""

from __future__ import annotations

import math

import numpy as np

from .formation import FormationSpec, shape_curve

__all__ = ["Renderer", "ROBOT_COLOURS", "RENDER_MODES", "BATCHED_RENDER_MODES", "RENDER_FPS"]

#: the render modes of the PettingZoo environment (``None``, no rendering, is also accepted)
RENDER_MODES: tuple[str, ...] = ("rgb_array", "human")
#: the render modes of :class:`~sync_formation_env.vector.BatchedEnv` (frames only: no window)
BATCHED_RENDER_MODES: tuple[str, ...] = tuple(m for m in RENDER_MODES if m != "human")
#: frames per second of the rendered video (``metadata["render_fps"]``)
RENDER_FPS = 25

ROBOT_COLOURS = np.array(
    [[31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189],
     [140, 86, 75], [227, 119, 194], [127, 127, 127], [188, 189, 34], [23, 190, 207]],
    dtype=np.uint8,
)  # fmt: skip


class Renderer:
    """Draws one environment's frame as an ``(size, size, 3)`` uint8 array.

    :param formation: the formation (for the shapes and the view size).
    :param size: image side in pixels.
    """

    def __init__(self, formation: FormationSpec, size: int = 512) -> None:
        if size < 64:
            raise ValueError(f"render size must be >= 64 px, got {size}")
        self.formation = formation
        self.size = size
        self.half_width = 1.35 * formation.max_extent() + 1.0  # [m]
        m_lo, m_hi = formation.power.bounds()
        m0 = float(formation.power.evaluate(np.zeros(1))[0][0])
        self._shapes = [m0, m_hi if abs(m_hi - m0) > abs(m_lo - m0) else m_lo]

    def _to_px(self, p: np.ndarray, centre: np.ndarray) -> np.ndarray:
        s = self.size / (2.0 * self.half_width)
        col = (p[..., 0] - centre[0]) * s + self.size / 2
        row = self.size / 2 - (p[..., 1] - centre[1]) * s
        return np.stack([row, col], axis=-1)

    def _segments(self, img: np.ndarray, p0: np.ndarray, p1: np.ndarray, colour, width: int = 1) -> None:
        length = float(np.max(np.linalg.norm(p1 - p0, axis=-1), initial=0.0))
        n = max(2, int(math.ceil(2.0 * length)) + 1)
        t = np.linspace(0.0, 1.0, n)[None, :, None]
        pts = (p0[:, None, :] + t * (p1 - p0)[:, None, :]).reshape(-1, 2)
        pts = np.rint(pts).astype(np.int64)
        r = width // 2
        for dr in range(-r, width - r):
            for dc in range(-r, width - r):
                rr, cc = pts[:, 0] + dr, pts[:, 1] + dc
                ok = (rr >= 0) & (rr < self.size) & (cc >= 0) & (cc < self.size)
                img[rr[ok], cc[ok]] = colour

    def _polyline(self, img: np.ndarray, pts: np.ndarray, colour, width: int = 1) -> None:
        self._segments(img, pts[:-1], pts[1:], colour, width)

    def _disk(self, img: np.ndarray, c: np.ndarray, radius: float, colour, ring: bool = False) -> None:
        r0, c0 = c
        lo_r, hi_r = int(max(0, math.floor(r0 - radius - 1))), int(min(self.size, math.ceil(r0 + radius + 2)))
        lo_c, hi_c = int(max(0, math.floor(c0 - radius - 1))), int(min(self.size, math.ceil(c0 + radius + 2)))
        if lo_r >= hi_r or lo_c >= hi_c:
            return
        rr, cc = np.mgrid[lo_r:hi_r, lo_c:hi_c]
        d = np.hypot(rr - r0, cc - c0)
        mask = (d <= radius) & (d >= radius - 2.0) if ring else d <= radius
        img[lo_r:hi_r, lo_c:hi_c][mask] = colour

    def render(
        self,
        pose: np.ndarray,
        desired: np.ndarray,
        centre: np.ndarray,
        power: float,
        axes: np.ndarray,
        half_axle: np.ndarray,
    ) -> np.ndarray:
        """One frame.

        :param pose: ``(N, 3)`` robot poses (x, y, θ).
        :param desired: ``(N, 2)`` desired positions.
        :param centre: ``(2,)`` formation centre.
        :param power: current shape exponent m.
        :param axes: ``(2,)`` current half-axes (a, b).
        :param half_axle: ``(N,)`` robot half-axle widths [m] (the drawn radius).
        """
        img = np.full((self.size, self.size, 3), 255, dtype=np.uint8)
        if not (np.all(np.isfinite(pose)) and np.all(np.isfinite(centre))):
            return img
        scale = self.size / (2.0 * self.half_width)
        for m in self._shapes:
            self._polyline(
                img, self._to_px(shape_curve(m, axes[0], axes[1], tuple(centre)), centre), (200, 200, 200), 1
            )
        self._polyline(img, self._to_px(shape_curve(power, axes[0], axes[1], tuple(centre)), centre), (90, 140, 230), 2)
        pos_px = self._to_px(pose[:, :2], centre)
        self._segments(img, pos_px, np.roll(pos_px, -1, axis=0), (170, 170, 170), 1)
        des_px = self._to_px(desired, centre)
        n = pose.shape[0]
        for i in range(n):
            colour = ROBOT_COLOURS[i % len(ROBOT_COLOURS)]
            self._disk(img, des_px[i], max(4.0, 0.35 * half_axle[i] * scale), colour, ring=True)
            self._disk(img, pos_px[i], max(3.0, half_axle[i] * scale), colour)
            tip = pose[i, :2] + 1.3 * half_axle[i] * np.array([math.cos(pose[i, 2]), math.sin(pose[i, 2])])
            self._segments(img, pos_px[i : i + 1], self._to_px(tip[None], centre), (0, 0, 0), 3)
        return img
