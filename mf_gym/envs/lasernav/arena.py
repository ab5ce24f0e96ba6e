"""The LaserNav arena, shared by every level: a 10 m × 10 m room with four box obstacles.

Coordinates are metres, the room is ``[0, 10] × [0, 10]``, angles are radians counter-clockwise
from the x axis. Every level builds its simulator from the same `OBSTACLES` and the same
walls, so a pose ``(x, y, θ)`` means the same place at every level and moves across the chain by
identity. This module also holds the numpy geometry that the kinematic level simulates with and
that every level uses to validate poses and to draw.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "MAX_RANGE",
    "MIN_RANGE",
    "OBSTACLES",
    "ROBOT_RADIUS",
    "ROOM_SIZE",
    "SEGMENTS",
    "Box",
    "beam_angles",
    "blocking_obstacle",
    "cast_rays",
    "collides",
    "render_arena",
]

#: Side of the square room [m].
ROOM_SIZE = 10.0
#: Radius of the disc-shaped robot [m]; it collides when an obstacle comes closer to its centre.
ROBOT_RADIUS = 0.2
#: Longest laser reading [m]; a beam that hits nothing reads this.
MAX_RANGE = 5.0
#: Shortest laser reading [m]: the observation space is ``[MIN_RANGE, MAX_RANGE]``, above 0.
MIN_RANGE = 1e-3
#: Default width of the laser fan [rad]: 7 beams π/8 apart span 6·π/8.
DEFAULT_FAN = 6.0 * np.pi / 8.0


class Box(NamedTuple):
    """An axis-aligned rectangular obstacle ``[x0, x1] × [y0, y1]`` with a name for messages."""

    name: str
    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def center(self) -> tuple[float, float]:
        """Centre of the box [m]."""
        return (0.5 * (self.x0 + self.x1), 0.5 * (self.y0 + self.y1))

    @property
    def half_extents(self) -> tuple[float, float]:
        """Half width and half height of the box [m]."""
        return (0.5 * (self.x1 - self.x0), 0.5 * (self.y1 - self.y0))

    def corners(self) -> list[tuple[float, float]]:
        """The four corners, counter-clockwise from ``(x0, y0)``."""
        return [(self.x0, self.y0), (self.x1, self.y0), (self.x1, self.y1), (self.x0, self.y1)]


#: The obstacles, the same at every level. The default start (5, 5) faces free space.
OBSTACLES: tuple[Box, ...] = (
    Box("box south-west", 2.0, 2.0, 3.5, 3.0),
    Box("box north-west", 1.5, 6.5, 3.0, 8.0),
    Box("box north-east", 6.0, 6.5, 8.5, 7.5),
    Box("box south-east", 7.0, 1.5, 8.0, 4.0),
)


def _segments() -> NDArray[np.float64]:
    """Every wall and obstacle edge as a segment ``(ax, ay, bx, by)``, shape ``(m, 4)``."""
    s = ROOM_SIZE
    room = [(0.0, 0.0), (s, 0.0), (s, s), (0.0, s)]
    rows = [(*room[i], *room[(i + 1) % 4]) for i in range(4)]
    for box in OBSTACLES:
        c = box.corners()
        rows.extend((*c[i], *c[(i + 1) % 4]) for i in range(4))
    return np.asarray(rows, dtype=np.float64)


#: Walls and obstacle edges, shape ``(m, 4)`` as ``(ax, ay, bx, by)``.
SEGMENTS: NDArray[np.float64] = _segments()
_A = SEGMENTS[:, :2]
_E = SEGMENTS[:, 2:] - SEGMENTS[:, :2]
_E_LEN2 = np.einsum("ij,ij->i", _E, _E)


def beam_angles(n_beams: int, fan: float = DEFAULT_FAN) -> NDArray[np.float64]:
    """Beam directions relative to the heading, evenly spread over ``[-fan/2, fan/2]``.

    With the defaults (7 beams, fan 6·π/8) the beams are π/8 apart, centred on the heading.

    Args:
        n_beams: Number of beams (at least 1; a single beam looks straight ahead).
        fan: Angle between the first and the last beam [rad].

    Returns:
        Shape ``(n_beams,)``, increasing (right to left).
    """
    if n_beams < 1:
        raise ValueError(f"n_beams must be at least 1, got {n_beams}")
    if n_beams == 1:
        return np.zeros(1)
    return np.linspace(-fan / 2.0, fan / 2.0, n_beams)


def cast_rays(
    x: float, y: float, theta: float, offsets: NDArray[np.float64], max_range: float = MAX_RANGE
) -> NDArray[np.float64]:
    """Distance from ``(x, y)`` along each beam to the first wall or obstacle edge.

    Vectorised over beams × segments: ray ``o + s·d`` meets segment ``a + u·e`` where
    ``s = (a - o) × e / (d × e)`` and ``u = (a - o) × d / (d × e)``.

    Args:
        x: Position [m].
        y: Position [m].
        theta: Heading [rad].
        offsets: Beam directions relative to the heading, shape ``(n,)``.
        max_range: Reading of a beam that hits nothing within range.

    Returns:
        Ranges [m], shape ``(n,)``, in ``[0, max_range]``.
    """
    ang = theta + offsets
    dx = np.cos(ang)[:, None]
    dy = np.sin(ang)[:, None]
    ox = _A[:, 0] - x
    oy = _A[:, 1] - y
    ex, ey = _E[:, 0], _E[:, 1]
    denom = dx * ey - dy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (ox * ey - oy * ex) / denom
        u = (ox * dy - oy * dx) / denom
    hit = (np.abs(denom) > 1e-12) & (s >= 0.0) & (u >= 0.0) & (u <= 1.0)
    s = np.where(hit, s, np.inf)
    return np.minimum(s.min(axis=1), max_range)


def _distances(x: float, y: float) -> NDArray[np.float64]:
    """Distance from ``(x, y)`` to every segment, shape ``(m,)``."""
    px = x - _A[:, 0]
    py = y - _A[:, 1]
    t = np.clip((px * _E[:, 0] + py * _E[:, 1]) / _E_LEN2, 0.0, 1.0)
    return np.hypot(px - t * _E[:, 0], py - t * _E[:, 1])


def collides(x: float, y: float, radius: float = ROBOT_RADIUS) -> bool:
    """Whether a disc of ``radius`` at ``(x, y)`` touches a wall or an obstacle (or is outside)."""
    if not (0.0 < x < ROOM_SIZE and 0.0 < y < ROOM_SIZE):
        return True
    if any(b.x0 <= x <= b.x1 and b.y0 <= y <= b.y1 for b in OBSTACLES):
        return True
    return bool(_distances(x, y).min() < radius)


def blocking_obstacle(x: float, y: float, radius: float = ROBOT_RADIUS) -> str | None:
    """Name of what a disc of ``radius`` at ``(x, y)`` would touch, or ``None`` when it is free."""
    s = ROOM_SIZE
    if not (radius <= x <= s - radius and radius <= y <= s - radius):
        return f"the room walls (the centre must lie in [{radius}, {s - radius}]²)"
    for b in OBSTACLES:
        cx = min(max(x, b.x0), b.x1)
        cy = min(max(y, b.y0), b.y1)
        if np.hypot(x - cx, y - cy) < radius:
            return b.name
    return None


def render_arena(
    pose: NDArray[np.float64],
    ranges: NDArray[np.float64],
    offsets: NDArray[np.float64],
    pixels_per_metre: int = 24,
) -> NDArray[np.uint8]:
    """Draw the room, the obstacles, the robot and its beams with numpy.

    Args:
        pose: ``(x, y, θ)``.
        ranges: The current readings, shape ``(n,)``.
        offsets: Beam directions relative to the heading, shape ``(n,)``.
        pixels_per_metre: Image scale.

    Returns:
        An RGB image, shape ``(H, W, 3)``, ``uint8``, with y pointing up.
    """
    ppm = pixels_per_metre
    size = int(ROOM_SIZE * ppm)
    img = np.full((size, size, 3), 245, dtype=np.uint8)
    img[:2], img[-2:], img[:, :2], img[:, -2:] = 40, 40, 40, 40

    def row(yv: float) -> int:
        return int(np.clip(size - 1 - yv * ppm, 0, size - 1))

    def col(xv: float) -> int:
        return int(np.clip(xv * ppm, 0, size - 1))

    for b in OBSTACLES:
        img[row(b.y1) : row(b.y0) + 1, col(b.x0) : col(b.x1) + 1] = (90, 90, 90)
    x, y, theta = (float(v) for v in pose)
    t = np.linspace(0.0, 1.0, 2 * ppm)
    for off, r in zip(offsets, ranges, strict=True):
        bx = x + t * r * np.cos(theta + off)
        by = y + t * r * np.sin(theta + off)
        rr = np.clip((size - 1 - by * ppm).astype(int), 0, size - 1)
        cc = np.clip((bx * ppm).astype(int), 0, size - 1)
        img[rr, cc] = (230, 60, 60)
    yy, xx = np.mgrid[0:size, 0:size]
    disc = (xx - x * ppm) ** 2 + (yy - (size - 1 - y * ppm)) ** 2 <= (ROBOT_RADIUS * ppm) ** 2
    img[disc] = (30, 90, 220)
    hx, hy = x + ROBOT_RADIUS * np.cos(theta), y + ROBOT_RADIUS * np.sin(theta)
    img[row(hy), col(hx)] = (255, 255, 255)
    return img
