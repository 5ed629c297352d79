"""The triple T-maze as one declarative description, and everything derived from it.

`MazeDescription` says only what a person would draw (docs/design.md §3): corridor centre lines, the
T-junctions and which of their branches carry doors, home, reward sites, landmark panels,
the bin grid and the named segments. Walls, door boxes, junction zones, analysis bins and
segment bins are all computed from it, never restated; `DEFAULT_MAZE` is the paper's maze.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

Point = tuple[float, float]

# Unit vectors of the four compass directions (x east, y north).
DIRECTIONS: dict[str, Point] = {
    "N": (0.0, 1.0),
    "S": (0.0, -1.0),
    "E": (1.0, 0.0),
    "W": (-1.0, 0.0),
}


@dataclass(frozen=True)
class Corridor:
    """An axis-aligned corridor, given by its centre line."""

    name: str
    start: Point
    end: Point


@dataclass(frozen=True)
class Junction:
    """A T-intersection: its centre and the branches whose junction end carries a door."""

    name: str
    center: Point
    door_branches: tuple[str, ...]


@dataclass(frozen=True)
class Landmark:
    """A grey wall panel centred on the wall that bounds a corridor point on one side."""

    name: str
    at: Point
    side: str  # compass side of the corridor the panel hangs on
    grey: int  # 0..255


@dataclass(frozen=True)
class Segment:
    """A named analysis segment: the bins of one corridor strictly between two junctions."""

    name: str
    corridor: str


@dataclass(frozen=True)
class Box:
    """An axis-aligned box on the floor: centre and half sizes (x, y, z), in metres."""

    name: str
    center: tuple[float, float, float]
    half: tuple[float, float, float]

    def contains_disk(self, x: np.ndarray, y: np.ndarray, radius: float) -> np.ndarray:
        """Whether disks of `radius` at (x, y) overlap this box's footprint."""
        dx = np.maximum(np.abs(x - self.center[0]) - self.half[0], 0.0)
        dy = np.maximum(np.abs(y - self.center[1]) - self.half[1], 0.0)
        return dx * dx + dy * dy < radius * radius


@dataclass(frozen=True)
class MazeDescription:
    """Everything a person would draw; see module docstring."""

    size: Point
    corridor_width: float
    wall_height: float
    corridors: tuple[Corridor, ...]
    junctions: tuple[Junction, ...]
    corners: tuple[Junction, ...]  # the return path's turns, with a door behind the robot
    home: Point
    home_doors: tuple[str, ...]
    rewards: tuple[Point, ...]  # reward 1..4, west to east
    landmarks: tuple[Landmark, ...]
    segments: tuple[Segment, ...]
    bin_size: Point = (0.08, 0.10)
    door_thickness: float = 0.01
    door_gap: float = 0.002  # between a door and the junction's corridor square
    outer_margin: float = 0.04  # outer walls extend this far past the envelope
    wall_grey: int = 140
    door_grey: int = 215
    floor_grey: int = 60


@dataclass(frozen=True)
class Maze:
    """A maze description with its derived geometry (walls, doors, zones, bins, segments)."""

    spec: MazeDescription
    walls: tuple[Box, ...] = field(init=False)
    doors: tuple[Box, ...] = field(init=False)
    panels: tuple[Box, ...] = field(init=False)
    bin_centers: np.ndarray = field(init=False)  # (B, 2)
    bin_cells: np.ndarray = field(init=False)  # (B, 2) column, row of each analysis bin
    segment_bins: dict[str, np.ndarray] = field(init=False)

    def __post_init__(self) -> None:
        set_ = functools.partial(object.__setattr__, self)
        set_("walls", tuple(_walls(self.spec)))
        set_("doors", tuple(_doors(self.spec)))
        set_("panels", tuple(_panels(self.spec)))
        centers, cells = _analysis_bins(self.spec)
        set_("bin_centers", centers)
        set_("bin_cells", cells)
        set_("segment_bins", {s.name: self._segment_bins(s) for s in self.spec.segments})

    # --- corridors and zones -------------------------------------------------------------
    @property
    def half_width(self) -> float:
        return self.spec.corridor_width / 2

    def corridor(self, name: str) -> Corridor:
        for c in self.spec.corridors:
            if c.name == name:
                return c
        raise KeyError(f"no corridor named {name!r}")

    def junction(self, name: str) -> Junction:
        for j in self.spec.junctions:
            if j.name == name:
                return j
        raise KeyError(f"no junction named {name!r}")

    def in_free_space(self, x: np.ndarray, y: np.ndarray, clearance: float = 0.0) -> np.ndarray:
        """Whether points lie in a corridor, at least `clearance` from its walls."""
        x, y = np.asarray(x, float), np.asarray(y, float)
        inside = np.zeros(np.broadcast(x, y).shape, bool)
        for lo, hi in _free_rectangles(self.spec):
            inside |= (
                (x >= lo[0] + clearance)
                & (x <= hi[0] - clearance)
                & (y >= lo[1] + clearance)
                & (y <= hi[1] - clearance)
            )
        return inside

    def door(self, name: str) -> Box:
        for d in self.doors:
            if d.name == name:
                return d
        raise KeyError(f"no door named {name!r}")

    @property
    def door_names(self) -> tuple[str, ...]:
        return tuple(d.name for d in self.doors)

    # --- analysis bins -------------------------------------------------------------------
    @functools.cached_property
    def _cell_lookup(self) -> np.ndarray:
        ncol, nrow = _grid_shape(self.spec)
        table = np.full((ncol, nrow), -1, np.int64)
        table[self.bin_cells[:, 0], self.bin_cells[:, 1]] = np.arange(len(self.bin_cells))
        return table

    def bin_index(self, xy: np.ndarray) -> np.ndarray:
        """Analysis bin of each point (T, 2) -> (T,); the nearest analysis bin within one cell
        for points whose own cell is not one (corners), -1 for points off the corridors or not
        finite (a pose a bag lacks)."""
        xy = np.atleast_2d(np.asarray(xy, float))
        bw, bh = self.spec.bin_size
        ncol, nrow = _grid_shape(self.spec)
        finite = np.isfinite(xy).all(axis=1)
        # clipped before the cast, so that no value (huge or not finite) meets an invalid cast
        cell = np.where(finite[:, None], np.floor(xy / (bw, bh)), 0.0)
        col, row = np.clip(cell, 0, (ncol - 1, nrow - 1)).astype(np.int64).T
        out = np.where(finite, self._cell_lookup[col, row], -1)
        missing = np.flatnonzero((out < 0) & finite)
        if missing.size:
            d = np.linalg.norm(xy[missing, None, :] - self.bin_centers[None], axis=2)
            nearest = d.argmin(axis=1)
            out[missing] = np.where(d[np.arange(missing.size), nearest] <= max(bw, bh), nearest, -1)
        return out

    def bin_distance(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Distance between analysis bins in bin units (Euclidean over grid columns and rows)."""
        da = self.bin_cells[np.asarray(a)] - self.bin_cells[np.asarray(b)]
        # Integer cells: the sum of squares is exact and sqrt correctly rounded on every CPU,
        # where the C library's hypot may take another path on another one.
        return np.sqrt(da[..., 0] * da[..., 0] + da[..., 1] * da[..., 1])

    def _segment_bins(self, segment: Segment) -> np.ndarray:
        c = self.corridor(segment.corridor)
        hw = self.half_width
        (x0, y0), (x1, y1) = c.start, c.end
        lo = (min(x0, x1) - hw, min(y0, y1) - hw)
        hi = (max(x0, x1) + hw, max(y0, y1) + hw)
        # strictly between the junction squares at the two ends of the corridor
        vertical = x0 == x1
        axis = 1 if vertical else 0
        lo_ax, hi_ax = lo[axis] + 2 * hw, hi[axis] - 2 * hw
        p = self.bin_centers
        sel = (
            (p[:, 0] >= lo[0])
            & (p[:, 0] <= hi[0])
            & (p[:, 1] >= lo[1])
            & (p[:, 1] <= hi[1])
            & (p[:, axis] > lo_ax)
            & (p[:, axis] < hi_ax)
        )
        return np.flatnonzero(sel)

    # --- sites ---------------------------------------------------------------------------
    @property
    def reward_sites(self) -> np.ndarray:
        """(4, 2) reward site centres, rewards 1..4 west to east."""
        return np.asarray(self.spec.rewards, float)

    def door_pass_distance(self, robot_radius: float, margin: float = 0.005) -> float:
        """How far past a junction centre the robot's centre must be before the branch's door
        can close behind it without touching it."""
        s = self.spec
        return self.half_width + s.door_gap + s.door_thickness + robot_radius + margin


def _inflated(c: Corridor, hw: float) -> tuple[Point, Point]:
    (x0, y0), (x1, y1) = c.start, c.end
    return (min(x0, x1) - hw, min(y0, y1) - hw), (max(x0, x1) + hw, max(y0, y1) + hw)


def _free_rectangles(spec: MazeDescription) -> list[tuple[Point, Point]]:
    hw = spec.corridor_width / 2
    return [_inflated(c, hw) for c in spec.corridors]


def _walls(spec: MazeDescription) -> list[Box]:
    """Solid space = the padded envelope minus the corridors, as few boxes as a greedy merge gives.

    The corridor edges cut the plane into a coarse grid (coordinate compression); each grid
    cell is free or solid, and runs of solid cells are merged along x, then along y.
    """
    rects = _free_rectangles(spec)
    m = spec.outer_margin
    xs = sorted({-m, spec.size[0] + m, *(v for r in rects for v in (r[0][0], r[1][0]))})
    ys = sorted({-m, spec.size[1] + m, *(v for r in rects for v in (r[0][1], r[1][1]))})
    xs = [round(v, 6) for v in xs]
    ys = [round(v, 6) for v in ys]
    xs, ys = sorted(set(xs)), sorted(set(ys))
    nx, ny = len(xs) - 1, len(ys) - 1
    solid = np.ones((nx, ny), bool)
    for i in range(nx):
        cx = (xs[i] + xs[i + 1]) / 2
        for j in range(ny):
            cy = (ys[j] + ys[j + 1]) / 2
            if any(lo[0] <= cx <= hi[0] and lo[1] <= cy <= hi[1] for lo, hi in rects):
                solid[i, j] = False
    # runs along x in each row, then merge identical runs of consecutive rows
    runs: dict[tuple[int, int], list[int]] = {}
    boxes: list[tuple[int, int, int, int]] = []  # i0, i1 (exclusive), j0, j1 (exclusive)
    for j in range(ny):
        i = 0
        row_runs = []
        while i < nx:
            if solid[i, j]:
                k = i
                while k < nx and solid[k, j]:
                    k += 1
                row_runs.append((i, k))
                i = k
            else:
                i += 1
        new_runs: dict[tuple[int, int], list[int]] = {}
        for r in row_runs:
            if r in runs:
                runs[r][1] = j + 1
                new_runs[r] = runs.pop(r)
            else:
                new_runs[r] = [j, j + 1]
        boxes.extend((r[0], r[1], v[0], v[1]) for r, v in runs.items())
        runs = new_runs
    boxes.extend((r[0], r[1], v[0], v[1]) for r, v in runs.items())
    h = spec.wall_height / 2
    out = []
    for n, (i0, i1, j0, j1) in enumerate(sorted(boxes, key=lambda b: (b[2], b[0]))):
        x0, x1, y0, y1 = xs[i0], xs[i1], ys[j0], ys[j1]
        out.append(
            Box(f"wall{n}", ((x0 + x1) / 2, (y0 + y1) / 2, h), ((x1 - x0) / 2, (y1 - y0) / 2, h))
        )
    return out


def _door_box(spec: MazeDescription, name: str, center: Point, branch: str) -> Box:
    hw = spec.corridor_width / 2
    ux, uy = DIRECTIONS[branch]
    off = hw + spec.door_gap + spec.door_thickness / 2
    c = (center[0] + ux * off, center[1] + uy * off, spec.wall_height / 2)
    t = spec.door_thickness / 2
    half = (t, hw, spec.wall_height / 2) if ux else (hw, t, spec.wall_height / 2)
    return Box(f"{name}_{branch}", c, half)


def _doors(spec: MazeDescription) -> list[Box]:
    turns = (*spec.junctions, *spec.corners)
    out = [_door_box(spec, j.name, j.center, b) for j in turns for b in j.door_branches]
    out += [_door_box(spec, "H", spec.home, b) for b in spec.home_doors]
    return out


def _panels(spec: MazeDescription) -> list[Box]:
    """Landmark panels: thin boxes 1 mm proud of the wall, 0.08 m wide, nearly wall high."""
    hw = spec.corridor_width / 2
    t = 0.002
    out = []
    for lm in spec.landmarks:
        ux, uy = DIRECTIONS[lm.side]
        off = hw - t - 0.001
        c = (lm.at[0] + ux * off, lm.at[1] + uy * off, spec.wall_height * 0.45)
        half = (t, 0.04, spec.wall_height * 0.4) if ux else (0.04, t, spec.wall_height * 0.4)
        out.append(Box(lm.name, c, half))
    return out


def _grid_shape(spec: MazeDescription) -> tuple[int, int]:
    bw, bh = spec.bin_size
    return int(np.ceil(spec.size[0] / bw - 1e-9)), int(np.ceil(spec.size[1] / bh - 1e-9))


def _analysis_bins(spec: MazeDescription) -> tuple[np.ndarray, np.ndarray]:
    """Bins of the grid whose centres lie in a corridor (docs/design.md §3)."""
    bw, bh = spec.bin_size
    ncol, nrow = _grid_shape(spec)
    rects = _free_rectangles(spec)
    centers, cells = [], []
    for r in range(nrow):
        for c in range(ncol):
            cx, cy = (c + 0.5) * bw, (r + 0.5) * bh
            if any(lo[0] <= cx <= hi[0] and lo[1] <= cy <= hi[1] for lo, hi in rects):
                centers.append((cx, cy))
                cells.append((c, r))
    return np.asarray(centers, float), np.asarray(cells, np.int64)


def paper_maze_description() -> MazeDescription:
    """The triple T-maze of docs/design.md §3 (after the paper's Figures 1 and 3)."""
    xs_reward = (0.22, 0.66, 0.94, 1.38)
    y_bottom, y_t1, y_t2, y_top = 0.06, 0.57, 0.88, 1.19
    x_w, x_e, x_home = 0.06, 1.54, 0.80
    corridors = (
        Corridor("bottom", (x_w, y_bottom), (x_e, y_bottom)),
        Corridor("seg1", (x_home, y_bottom), (x_home, y_t1)),
        Corridor("t1_arms", (0.44, y_t1), (1.16, y_t1)),
        Corridor("seg3-1", (0.44, y_t1), (0.44, y_t2)),
        Corridor("seg3-2", (1.16, y_t1), (1.16, y_t2)),
        Corridor("t2l_arms", (0.22, y_t2), (0.66, y_t2)),
        Corridor("t2r_arms", (0.94, y_t2), (1.38, y_t2)),
        *(Corridor(f"reward{k + 1}", (x, y_t2), (x, y_top)) for k, x in enumerate(xs_reward)),
        Corridor("top", (x_w, y_top), (x_e, y_top)),
        Corridor("seg8-1", (x_w, y_bottom), (x_w, y_top)),
        Corridor("seg8-2", (x_e, y_bottom), (x_e, y_top)),
    )
    junctions = (
        Junction("T1", (x_home, y_t1), ("W", "E")),
        Junction("T2L", (0.44, y_t2), ("W", "E")),
        Junction("T2R", (1.16, y_t2), ("W", "E")),
        # past T3_k the robot must take the nearer return: only the far side carries a door
        *(
            Junction(f"T3_{k + 1}", (x, y_top), ("S", "E" if k < 2 else "W"))
            for k, x in enumerate(xs_reward)
        ),
    )
    # Down a return and along the bottom corridor a door closes behind the robot at each turn,
    # so that it cannot go back up the return it came down.
    corners = (
        Junction("C8_1_top", (x_w, y_top), ("S",)),
        Junction("C8_1_bottom", (x_w, y_bottom), ("E",)),
        Junction("C8_2_top", (x_e, y_top), ("S",)),
        Junction("C8_2_bottom", (x_e, y_bottom), ("W",)),
    )
    # West and east halves are mirror images; the panels' grey levels tell them apart.
    landmarks = (
        Landmark("lm_t1", (x_home, y_t1), "N", 250),
        Landmark("lm_t1_west_end", (0.44, y_t1), "W", 30),
        Landmark("lm_t1_east_end", (1.16, y_t1), "E", 190),
        Landmark("lm_t2l", (0.44, y_t2), "N", 95),
        Landmark("lm_t2r", (1.16, y_t2), "N", 240),
        Landmark("lm_top1", (xs_reward[0], y_top), "N", 20),
        Landmark("lm_top2", (xs_reward[1], y_top), "N", 110),
        Landmark("lm_top3", (xs_reward[2], y_top), "N", 175),
        Landmark("lm_top4", (xs_reward[3], y_top), "N", 230),
        Landmark("lm_return_west", (x_w, 0.62), "W", 80),
        Landmark("lm_return_east", (x_e, 0.62), "E", 200),
    )
    segments = tuple(Segment(n, n) for n in ("seg1", "seg3-1", "seg3-2", "seg8-1", "seg8-2"))
    return MazeDescription(
        size=(1.60, 1.25),
        corridor_width=0.11,
        wall_height=0.10,
        corridors=corridors,
        junctions=junctions,
        corners=corners,
        home=(x_home, y_bottom),
        home_doors=("W", "E"),
        rewards=tuple((x, (y_t2 + y_top) / 2) for x in xs_reward),
        landmarks=landmarks,
        segments=segments,
    )


DEFAULT_MAZE = Maze(paper_maze_description())
