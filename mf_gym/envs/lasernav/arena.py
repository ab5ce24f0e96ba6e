"""The LaserNav arenas, shared by every level: a 10 m × 10 m room with box obstacles.

Coordinates are metres, the room is ``[0, 10] × [0, 10]``, angles are radians counter-clockwise
from the x axis. An `Arena` is the room and its obstacles;
every level of a chain builds its simulator from the same arena, so a pose ``(x, y, θ)`` means
the same place at every level and moves across the chain by identity. The arena also holds the
numpy geometry that the kinematic level simulates with and that every level uses to validate
poses and to draw.

Two arenas ship (`ARENAS`):

* ``"cluttered"`` (`CLUTTERED`, the default of ``mf_gym/LaserNav-v0`` and ``LaserNav180-v0``):
  the four boxes of the open arena and eight pillars and wall stubs between them, as in the
  paper's cluttered arena: an untrained (random) robot collides about once every 18 steps.
* ``"open"`` (`OPEN`, ``mf_gym/LaserNavOpen-v0``): the four boxes only, the arena of the
  earlier releases. A random robot collides about once every 42 steps there and stays in the
  open middle, so it earns 81 % of what a scripted obstacle avoider does (67 % when cluttered;
  docs/chains.md has the measurement).

The module-level functions (`cast_rays`, `collides`, `blocking_obstacle`, `render_arena`) and
constants (`OBSTACLES`, `SEGMENTS`) are those of the default arena, `DEFAULT_ARENA`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "ARENAS",
    "CLUTTERED",
    "DEFAULT_ARENA",
    "MAX_RANGE",
    "MIN_RANGE",
    "OBSTACLES",
    "OPEN",
    "ROBOT_RADIUS",
    "ROOM_SIZE",
    "SEGMENTS",
    "Arena",
    "Box",
    "beam_angles",
    "blocking_obstacle",
    "cast_rays",
    "collides",
    "get_arena",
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


class Arena:
    """The room ``[0, ROOM_SIZE]²`` and its obstacles, with the geometry every level shares.

    Args:
        name: What messages and ``make_lasernav(arena=...)`` call it.
        obstacles: The boxes, each inside the room and of positive size.

    Raises:
        ValueError: Naming the box, when one is empty or leaves the room.

    Example:
        >>> arena = Arena("one box", (Box("box", 4.0, 4.0, 6.0, 6.0),))
        >>> arena.collides(5.0, 5.0), arena.blocking_obstacle(2.0, 2.0) is None
        (True, True)
        >>> float(arena.cast_rays(1.0, 5.0, 0.0, np.zeros(1))[0])
        3.0
    """

    def __init__(self, name: str, obstacles: tuple[Box, ...]) -> None:
        for b in obstacles:
            inside = 0.0 <= b.x0 < b.x1 <= ROOM_SIZE and 0.0 <= b.y0 < b.y1 <= ROOM_SIZE
            if not inside:
                raise ValueError(
                    f"arena {name!r}: obstacle {b.name!r} must be a non-empty box inside "
                    f"[0, {ROOM_SIZE}]², got {tuple(b)[1:]}"
                )
        self.name = str(name)
        self.obstacles = tuple(obstacles)
        s = ROOM_SIZE
        room = [(0.0, 0.0), (s, 0.0), (s, s), (0.0, s)]
        rows = [(*room[i], *room[(i + 1) % 4]) for i in range(4)]
        for box in self.obstacles:
            c = box.corners()
            rows.extend((*c[i], *c[(i + 1) % 4]) for i in range(4))
        #: Walls and obstacle edges, shape ``(m, 4)`` as ``(ax, ay, bx, by)``.
        self.segments: NDArray[np.float64] = np.asarray(rows, dtype=np.float64)
        self._a = self.segments[:, :2]
        self._e = self.segments[:, 2:] - self.segments[:, :2]
        self._e_len2 = np.einsum("ij,ij->i", self._e, self._e)

    def __repr__(self) -> str:
        return f"Arena({self.name!r}, {len(self.obstacles)} obstacles)"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Arena) and (self.name, self.obstacles) == (
            other.name,
            other.obstacles,
        )

    def __hash__(self) -> int:
        return hash((self.name, self.obstacles))

    def cast_rays(
        self,
        x: float,
        y: float,
        theta: float,
        offsets: NDArray[np.float64],
        max_range: float = MAX_RANGE,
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
        ox = self._a[:, 0] - x
        oy = self._a[:, 1] - y
        ex, ey = self._e[:, 0], self._e[:, 1]
        denom = dx * ey - dy * ex
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (ox * ey - oy * ex) / denom
            u = (ox * dy - oy * dx) / denom
        hit = (np.abs(denom) > 1e-12) & (s >= 0.0) & (u >= 0.0) & (u <= 1.0)
        s = np.where(hit, s, np.inf)
        return np.minimum(s.min(axis=1), max_range)

    def _distances(self, x: float, y: float) -> NDArray[np.float64]:
        """Distance from ``(x, y)`` to every segment, shape ``(m,)``."""
        px = x - self._a[:, 0]
        py = y - self._a[:, 1]
        t = np.clip((px * self._e[:, 0] + py * self._e[:, 1]) / self._e_len2, 0.0, 1.0)
        return np.hypot(px - t * self._e[:, 0], py - t * self._e[:, 1])

    def collides(self, x: float, y: float, radius: float = ROBOT_RADIUS) -> bool:
        """Whether a disc of ``radius`` at ``(x, y)`` touches a wall or an obstacle (or is
        outside the room)."""
        if not (0.0 < x < ROOM_SIZE and 0.0 < y < ROOM_SIZE):
            return True
        if any(b.x0 <= x <= b.x1 and b.y0 <= y <= b.y1 for b in self.obstacles):
            return True
        return bool(self._distances(x, y).min() < radius)

    def blocking_obstacle(self, x: float, y: float, radius: float = ROBOT_RADIUS) -> str | None:
        """Name of what a disc of ``radius`` at ``(x, y)`` would touch, or ``None`` when free."""
        s = ROOM_SIZE
        if not (radius <= x <= s - radius and radius <= y <= s - radius):
            return f"the room walls (the centre must lie in [{radius}, {s - radius}]²)"
        for b in self.obstacles:
            cx = min(max(x, b.x0), b.x1)
            cy = min(max(y, b.y0), b.y1)
            if np.hypot(x - cx, y - cy) < radius:
                return f"{b.name} of the {self.name} arena"
        return None

    def render(
        self,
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

        for b in self.obstacles:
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


#: The four boxes of the open arena (the arena of the earlier releases).
_BOXES: tuple[Box, ...] = (
    Box("box south-west", 2.0, 2.0, 3.5, 3.0),
    Box("box north-west", 1.5, 6.5, 3.0, 8.0),
    Box("box north-east", 6.0, 6.5, 8.5, 7.5),
    Box("box south-east", 7.0, 1.5, 8.0, 4.0),
)

#: The open arena: four boxes around a free middle; the start (5, 5) faces the east wall.
OPEN = Arena("open", _BOXES)

#: The cluttered arena: the open arena's boxes and eight pillars and wall stubs between them.
#: The start (5, 5) faces a pillar 1.2 m ahead; every passage is at least 0.8 m wide (a robot
#: turning at full rate sweeps a 0.8 m circle).
CLUTTERED = Arena(
    "cluttered",
    (
        *_BOXES,
        Box("pillar east", 6.2, 4.8, 6.8, 5.6),
        Box("pillar south", 4.4, 3.4, 5.2, 3.9),
        Box("pillar west", 3.3, 4.9, 3.8, 5.7),
        Box("pillar north", 4.6, 6.2, 5.2, 6.8),
        Box("stub south", 5.0, 0.0, 5.5, 1.6),
        Box("stub east", 8.6, 5.0, 10.0, 5.5),
        Box("stub west", 0.0, 3.6, 1.1, 4.1),
        Box("stub north", 3.4, 8.9, 3.9, 10.0),
    ),
)

#: The shipped arenas by name (``make_lasernav(arena=...)``).
ARENAS: dict[str, Arena] = {a.name: a for a in (CLUTTERED, OPEN)}

#: The arena of ``mf_gym/LaserNav-v0`` and of a level made without one.
DEFAULT_ARENA = CLUTTERED

#: The default arena's obstacles.
OBSTACLES: tuple[Box, ...] = DEFAULT_ARENA.obstacles
#: The default arena's walls and obstacle edges, shape ``(m, 4)`` as ``(ax, ay, bx, by)``.
SEGMENTS: NDArray[np.float64] = DEFAULT_ARENA.segments


def get_arena(arena: str | Arena) -> Arena:
    """An arena, or the shipped arena of that name.

    Raises:
        ValueError: For a name that is not in `ARENAS` (the message lists them).
        TypeError: For anything else than a name or an `Arena`.

    Example:
        >>> get_arena("open") is OPEN
        True
    """
    if isinstance(arena, Arena):
        return arena
    if not isinstance(arena, str):
        raise TypeError(f"arena must be a name or an Arena, got {type(arena).__name__}")
    if arena not in ARENAS:
        raise ValueError(f"unknown LaserNav arena {arena!r}; choose from: {', '.join(ARENAS)}")
    return ARENAS[arena]


def beam_angles(n_beams: int, fan: float = DEFAULT_FAN) -> NDArray[np.float64]:
    """Beam directions relative to the heading, evenly spread over ``[-fan/2, fan/2]``.

    With the defaults (7 beams, fan 6·π/8) the beams are π/8 apart, centred on the heading.

    Args:
        n_beams: Number of beams (at least 1; a single beam looks straight ahead).
        fan: Angle between the first and the last beam [rad].

    Returns:
        Shape ``(n_beams,)``, increasing (right to left).

    Raises:
        ValueError: When ``n_beams`` is below 1.
    """
    if n_beams < 1:
        raise ValueError(f"n_beams must be at least 1, got {n_beams}")
    if n_beams == 1:
        return np.zeros(1)
    return np.linspace(-fan / 2.0, fan / 2.0, n_beams)


def cast_rays(
    x: float, y: float, theta: float, offsets: NDArray[np.float64], max_range: float = MAX_RANGE
) -> NDArray[np.float64]:
    """`Arena.cast_rays` in the default arena."""
    return DEFAULT_ARENA.cast_rays(x, y, theta, offsets, max_range)


def collides(x: float, y: float, radius: float = ROBOT_RADIUS) -> bool:
    """`Arena.collides` in the default arena."""
    return DEFAULT_ARENA.collides(x, y, radius)


def blocking_obstacle(x: float, y: float, radius: float = ROBOT_RADIUS) -> str | None:
    """`Arena.blocking_obstacle` in the default arena."""
    return DEFAULT_ARENA.blocking_obstacle(x, y, radius)


def render_arena(
    pose: NDArray[np.float64],
    ranges: NDArray[np.float64],
    offsets: NDArray[np.float64],
    pixels_per_metre: int = 24,
) -> NDArray[np.uint8]:
    """`Arena.render` of the default arena."""
    return DEFAULT_ARENA.render(pose, ranges, offsets, pixels_per_metre)
