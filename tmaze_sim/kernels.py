"""Compiled (numba) kernels for the per-step work of the batch simulator.

Each kernel computes exactly, bit for bit, what the numpy or MuJoCo code it replaces computed;
only the number of calls (and of geoms a ray is tested against) goes down.

Rays: `mj_ray` tests every geom of the model against every ray. The maze is made of boxes, so
`RayGrid` files each sensed box under the cells of a 2-D grid it overlaps, and a ray walks the
cells it crosses in order (Amanatides and Woo's traversal), testing only the boxes filed there
with MuJoCo's own ray-box arithmetic (ray_box in MuJoCo's engine_ray.c), and stops once its
nearest hit lies before the far side of the cell it is in: no box further on can be nearer.
Ties go to the lower geom id, as in mj_ray. IR rays stop at a cut-off (a sensor reads +inf
beyond its range, whatever lies there).

The kernels take their output arrays from the caller and run without numba's reference counting
(_nrt=False: counting the arrays passed to the per-ray helpers made the ray kernel 3 times
slower), with numpy's floating-point error model (IEEE results, no division checks) and without
the GIL, so that a lane's kernels run beside another lane's Python (tmaze_evolver.fast).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from .robot import CAMERA_HEIGHT, CAMERA_WIDTH, N_ACCEL, N_IR

MJ_MINVAL = 1e-15  # MuJoCo's mjMINVAL
GRID_CELL = 0.1  # m (0.05 and 0.2 measured slower)
GRID_MARGIN = 1e-6  # m: boxes are filed under every cell they come this close to
PREFILTER_MARGIN = 1e-9  # m, far above the rounding error of either test
# A step's rays: the IR sensors', then one per camera column; its noise: IR, accelerometer, pixels.
CAMERA_RAYS = N_IR
ACCEL_NOISE_COL, PIXEL_NOISE_COL = N_IR, N_IR + N_ACCEL


# The kernels' structured arguments: named tuples, which numba passes as plain tuples (one field
# read is one load), built once per simulator by the code that owns the numbers.
class RayBoxes(NamedTuple):
    """The sensed boxes, in geom-id order: centres (B, 3), orientations (B, 9), half sizes
    (B, 3), door index or -1 for a box always sensed, geom ids, and the prefilter's corners."""

    pos: np.ndarray
    mat: np.ndarray
    half: np.ndarray
    door: np.ndarray
    geom: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


class GridShape(NamedTuple):
    """The ray grid: its south-west corner, cell side (m) and cells along x and y."""

    x0: float
    y0: float
    cell: float
    nx: int
    ny: int


class GridCells(NamedTuple):
    """Which boxes each cell files: cell c's are items[start[c]:start[c + 1]]."""

    start: np.ndarray
    items: np.ndarray


class IrModel(NamedTuple):
    """The IR sensor's tables (sensing.ir_distances): distance -> raw value and its noise, the
    inverse table, and the range beyond which a sensor reads +inf."""

    table_distance: np.ndarray
    table_raw: np.ndarray
    table_noise: np.ndarray
    raw_reversed: np.ndarray
    distance_reversed: np.ndarray
    max_range: float


class CameraShading(NamedTuple):
    """CameraModel.image's numbers: per pixel the ray's elevation tangent and cosine and the
    distance at which it meets the floor; per geom its grey and z range; the greys of the
    landmark backing, the floor and the background; wall height, camera height, the shading
    length and the pixel noise (grey levels)."""

    tan_elevation: np.ndarray
    cos_elevation: np.ndarray
    floor_reach: np.ndarray
    geom_grey: np.ndarray
    geom_zrange: np.ndarray
    backing_grey: float
    floor_grey: float
    wall_height: float
    camera_z: float
    background_grey: float
    shading_length: float
    pixel_noise: float


class AccelModel(NamedTuple):
    """sensing.accelerometer's numbers: noise (m/s^2), control period (s), gravity (m/s^2)."""

    noise: float
    period: float
    gravity: float


class TaskRules(NamedTuple):
    """The numbers task_flags tests against (DoorLogic builds them): the stem's x and the
    corridors' half width, the y past which a lap starts, how far past a turn a robot has
    passed it, the y of the top corridor's test, the reward radius, home and its radius, the
    doors-behind turns' centres and directions, the reward sites, the top junctions' x, and
    the codes of task.Phase."""

    stem_x: float
    half_width: float
    lap_y: float
    pass_distance: float
    top_y: float
    reward_radius: float
    home: np.ndarray
    home_radius: float
    behind_centers: np.ndarray
    behind_directions: np.ndarray
    reward_sites: np.ndarray
    t3_x: np.ndarray
    home_phase: int
    outbound_phase: int
    return_phase: int


# task_flags' return value: which of its tests held for any row, one bit each.
LAP_STARTED, PASSED_TURN, ENTERING_REWARD, TOP_REACHED, HOME_REACHED = 1, 2, 4, 8, 16


@nb.njit(cache=True, inline="always", error_model="numpy")
def _face(lp_i, lv_i, size_i, lp_j, lv_j, size_j, lp_k, lv_k, size_k, x):
    """ray_box's test of the two faces normal to one axis; the nearer accepted hit, or x."""
    if abs(lv_i) > MJ_MINVAL:
        for side in (-1.0, 1.0):
            sol = (side * size_i - lp_i) / lv_i
            if sol >= 0:
                q0 = lp_j + sol * lv_j
                q1 = lp_k + sol * lv_k
                if abs(q0) <= size_j and abs(q1) <= size_k and (x < 0 or sol < x):
                    x = sol
    return x


@nb.njit(cache=True, inline="always", error_model="numpy")
def _ray_box(pos, mat, size, b, p0, p1, p2, v0, v1, v2):
    """MuJoCo's ray_box for box b: distance along the ray to the box, or -1."""
    s0, s1, s2 = size[b, 0], size[b, 1], size[b, 2]
    # bounding sphere test (ray_sphere with ray_quad)
    ssz = s0 * s0 + s1 * s1 + s2 * s2
    d0, d1, d2 = p0 - pos[b, 0], p1 - pos[b, 1], p2 - pos[b, 2]
    a = v0 * v0 + v1 * v1 + v2 * v2
    bb = v0 * d0 + v1 * d1 + v2 * d2
    c = d0 * d0 + d1 * d1 + d2 * d2 - ssz
    det = bb * bb - a * c
    if det < MJ_MINVAL:
        return -1.0
    det = math.sqrt(det)
    if not ((-bb - det) / a >= 0 or (-bb + det) / a >= 0):
        return -1.0
    # ray_map: the ray in the box frame
    m0, m1, m2, m3, m4, m5 = mat[b, 0], mat[b, 1], mat[b, 2], mat[b, 3], mat[b, 4], mat[b, 5]
    m6, m7, m8 = mat[b, 6], mat[b, 7], mat[b, 8]
    l0 = m0 * d0 + m3 * d1 + m6 * d2
    l1 = m1 * d0 + m4 * d1 + m7 * d2
    l2 = m2 * d0 + m5 * d1 + m8 * d2
    w0 = m0 * v0 + m3 * v1 + m6 * v2
    w1 = m1 * v0 + m4 * v1 + m7 * v2
    w2 = m2 * v0 + m5 * v1 + m8 * v2
    x = _face(l0, w0, s0, l1, w1, s1, l2, w2, s2, -1.0)
    x = _face(l1, w1, s1, l0, w0, s0, l2, w2, s2, x)
    return _face(l2, w2, s2, l0, w0, s0, l1, w1, s1, x)


@nb.njit(cache=True, inline="always", error_model="numpy")
def _may_hit(lo, hi, b, p0, p1, p2, inv0, inv1):
    """Whether a horizontal ray can meet box b grown by PREFILTER_MARGIN: a cheap slab test
    that never rejects a box ray_box would accept, so that ray_box runs on few boxes."""
    if p2 < lo[b, 2] or p2 > hi[b, 2]:
        return False
    t_in, t_out = -math.inf, math.inf
    if inv0 == math.inf:  # a ray along y: x must lie within the slab
        if p0 < lo[b, 0] or p0 > hi[b, 0]:
            return False
    else:
        t1, t2 = (lo[b, 0] - p0) * inv0, (hi[b, 0] - p0) * inv0
        t_in, t_out = min(t1, t2), max(t1, t2)
    if inv1 == math.inf:
        if p1 < lo[b, 1] or p1 > hi[b, 1]:
            return False
    else:
        t1, t2 = (lo[b, 1] - p1) * inv1, (hi[b, 1] - p1) * inv1
        t_in, t_out = max(t_in, min(t1, t2)), min(t_out, max(t1, t2))
    return t_in <= t_out and t_out >= 0


# _nrt is a private numba option, absent from numba's type stubs
@nb.njit(cache=True, error_model="numpy", _nrt=False, nogil=True)  # type: ignore[call-overload]
def _cast_all(p0, p1, p2, v0, v1, v2, row, closed, box_pos, box_mat, box_size, box_door):
    """mj_ray's loop over every box (for a ray from outside the grid)."""
    best, best_box = -1.0, -1
    for bx in range(len(box_door)):
        if box_door[bx] >= 0 and not closed[row, box_door[bx]]:
            continue
        d = _ray_box(box_pos, box_mat, box_size, bx, p0, p1, p2, v0, v1, v2)
        if d >= 0 and (best < 0 or d < best):
            best, best_box = d, bx
    return best, best_box


@nb.njit(cache=True, inline="always")
def _axis_walk(v, i, h, origin, p):
    """One axis of the grid walk for a ray at p moving v per unit: the cell step (+1, -1, 0),
    the ray distance to the next cell border, and the distance between borders."""
    if v > 0:
        return 1, ((i + 1) * h + origin - p) / v, h / v
    if v < 0:
        return -1, (i * h + origin - p) / v, -h / v
    return 0, math.inf, math.inf


@nb.njit(cache=True, inline="always", error_model="numpy")
def _cast(
    p0,
    p1,
    p2,
    v0,
    v1,
    v2,
    cutoff,
    row,
    closed,
    box_pos,
    box_mat,
    box_size,
    box_door,
    lo,
    hi,
    grid,
    start,
    items,
):
    """Nearest box hit of one ray: (distance, box index), (-1, -1) for none within cutoff."""
    x0, y0, h, nx, ny = grid.x0, grid.y0, grid.cell, grid.nx, grid.ny
    best, best_box = -1.0, -1
    fx, fy = (p0 - x0) / h, (p1 - y0) / h
    if not (0 <= fx < nx and 0 <= fy < ny):  # outside the grid: test every box
        return _cast_all(p0, p1, p2, v0, v1, v2, row, closed, box_pos, box_mat, box_size, box_door)
    ix, iy = int(fx), int(fy)
    inf = math.inf
    inv0 = 1.0 / v0 if v0 != 0 else inf
    inv1 = 1.0 / v1 if v1 != 0 else inf
    sx, tx, dtx = _axis_walk(v0, ix, h, x0, p0)
    sy, ty, dty = _axis_walk(v1, iy, h, y0, p1)
    while True:
        cell = iy * nx + ix
        for k in range(start[cell], start[cell + 1]):
            bx = items[k]
            if box_door[bx] >= 0 and not closed[row, box_door[bx]]:
                continue
            if not _may_hit(lo, hi, bx, p0, p1, p2, inv0, inv1):
                continue
            d = _ray_box(box_pos, box_mat, box_size, bx, p0, p1, p2, v0, v1, v2)
            if d >= 0 and (best < 0 or d < best or (d == best and bx < best_box)):
                best, best_box = d, bx
        t_exit = min(tx, ty)
        if best >= 0 and best < t_exit - GRID_MARGIN:
            break
        if t_exit > cutoff:
            break
        if tx < ty:
            ix += sx
            tx += dtx
        else:
            iy += sy
            ty += dty
        if not (0 <= ix < nx and 0 <= iy < ny):
            break
    return best, best_box


# _nrt is a private numba option, absent from numba's type stubs
@nb.njit(cache=True, error_model="numpy", _nrt=False, nogil=True)  # type: ignore[call-overload]
def cast_rays(
    pose,
    cos_yaw,
    sin_yaw,
    rows,
    origins,
    directions,
    cutoffs,
    closed,
    boxes,
    grid,
    cells,
    out_d,
    out_g,
):
    """Ray distances (len(rows), R) and geom ids of robots at pose (n, 3), with their yaw's
    cosine and sine, rays given in the body frame (R, 3); -1 for no hit. boxes: RayBoxes,
    grid: GridShape, cells: GridCells; closed: (N, doors) door state by row."""
    box_pos, box_mat, box_size, box_door, box_geom = (
        boxes.pos, boxes.mat, boxes.half, boxes.door, boxes.geom,
    )  # fmt: skip
    lo, hi = boxes.lo, boxes.hi
    start, items = cells.start, cells.items
    n, nray = len(rows), len(origins)
    for r in range(n):
        x, y, c, s = pose[r, 0], pose[r, 1], cos_yaw[r], sin_yaw[r]
        for j in range(nray):
            o0, o1, v0, v1 = origins[j, 0], origins[j, 1], directions[j, 0], directions[j, 1]
            # the world-frame ray, as RayLayout.world_rays computes it
            p0 = x + c * o0 - s * o1
            p1 = y + s * o0 + c * o1
            w0 = c * v0 - s * v1
            w1 = s * v0 + c * v1
            d, bx = _cast(
                p0, p1, origins[j, 2], w0, w1, 0.0, cutoffs[j], rows[r], closed,
                box_pos, box_mat, box_size, box_door, lo, hi, grid, start, items,
            )  # fmt: skip
            out_d[r, j] = d
            out_g[r, j] = box_geom[bx] if bx >= 0 else -1


class RayGrid:
    """The sensed boxes of a model and the grid that files them (see module docstring).

    geoms: ids of the box geoms rays may hit; door_of: per geom its door index, or -1 for a
    geom always sensed; xpos (ngeom, 3), xmat (ngeom, 9): their poses (static geoms)."""

    def __init__(
        self,
        geoms: np.ndarray,
        door_of: np.ndarray,
        xpos: np.ndarray,
        xmat: np.ndarray,
        size: np.ndarray,
    ) -> None:
        order = np.argsort(geoms)  # ties go to the lower geom id, as in mj_ray
        g = np.asarray(geoms)[order]
        pos, mat, half = (np.ascontiguousarray(a[g], np.float64) for a in (xpos, xmat, size))
        if not np.array_equal(mat, np.tile(np.eye(3).ravel(), (len(g), 1))):
            raise ValueError("RayGrid files axis-aligned boxes only")
        doors = np.asarray(door_of)[order].astype(np.int64)
        lo, hi = pos - half - PREFILTER_MARGIN, pos + half + PREFILTER_MARGIN
        self.boxes = RayBoxes(pos, mat, half, doors, g, lo, hi)
        lo = (pos - half)[:, :2] - GRID_MARGIN
        hi = (pos + half)[:, :2] + GRID_MARGIN
        origin = lo.min(axis=0)
        counts = np.ceil((hi.max(axis=0) - origin) / GRID_CELL).astype(int)
        self.grid = GridShape(float(origin[0]), float(origin[1]), GRID_CELL, *map(int, counts))
        first = np.floor((lo - origin) / GRID_CELL).astype(int)
        last = np.minimum(np.floor((hi - origin) / GRID_CELL).astype(int), counts - 1)
        filed: list[list[int]] = [[] for _ in range(counts[0] * counts[1])]
        for b in range(len(g)):
            for iy in range(first[b, 1], last[b, 1] + 1):
                for ix in range(first[b, 0], last[b, 0] + 1):
                    filed[iy * counts[0] + ix].append(b)
        start = np.cumsum([0] + [len(c) for c in filed])
        self.cells = GridCells(
            start.astype(np.int64), np.array([b for c in filed for b in c], np.int64)
        )

    def cast(
        self,
        pose: np.ndarray,
        cos_yaw: np.ndarray,
        sin_yaw: np.ndarray,
        rows: np.ndarray,
        origins: np.ndarray,
        directions: np.ndarray,
        cutoffs: np.ndarray,
        closed: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Distances and geom ids (len(rows), R) of body-frame rays from robots at pose (with
        their yaws' cosines and sines); rows: the robots' batch rows, for the door state."""
        dist = np.empty((len(rows), len(origins)))
        geom = np.empty((len(rows), len(origins)), np.int32)
        cast_rays(
            pose,
            cos_yaw,
            sin_yaw,
            np.asarray(rows, np.int64),
            origins,
            directions,
            cutoffs,
            closed,
            self.boxes,
            self.grid,
            self.cells,
            dist,
            geom,
        )
        return dist, geom


# --- counter-based noise ----------------------------------------------------------------------
@nb.njit(cache=True, inline="always")
def _splitmix64(x):
    """The splitmix64 finaliser: a bijective 64-bit mix (wrapping arithmetic is intended)."""
    x = x + np.uint64(0x9E3779B97F4A7C15)
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x ^ (x >> np.uint64(31))


# _nrt is a private numba option, absent from numba's type stubs
@nb.njit(cache=True, _nrt=False, nogil=True)  # type: ignore[call-overload]
def _counter_bits(seed, step, channel_key, out):
    for r in range(out.shape[0]):
        key = _splitmix64(np.uint64(seed[r]) * np.uint64(0x632BE59BD9B4E019))
        key = _splitmix64(key ^ (np.uint64(step[r]) + np.uint64(1)))
        key = _splitmix64(key ^ channel_key)
        for k in range(out.shape[1]):
            out[r, k] = _splitmix64(key + np.uint64(k) * np.uint64(0xD1B54A32D192ED03))


def counter_bits(seed: np.ndarray, step: np.ndarray, channel: int, n: int) -> np.ndarray:
    """(N, n) 64-bit hashes of (trial seed, step, channel, index): one stream key per trial,
    step and channel, then one mix per index."""
    seed, step = np.asarray(seed, np.int64).reshape(-1), np.asarray(step, np.int64).reshape(-1)
    out = np.empty((len(seed), n), np.uint64)
    _counter_bits(seed, np.broadcast_to(step, seed.shape), np.uint64(channel << 32), out)
    return out


# _nrt is a private numba option, absent from numba's type stubs
@nb.njit(cache=True, error_model="numpy", _nrt=False, nogil=True)  # type: ignore[call-overload]
def box_muller(bits, log_u1, normals):
    """Box-Muller on the two 32-bit halves of each hash: normals (N, n) from the hashes (N, m)
    and log_u1 = log of their upper halves as uniforms (computed by numpy, whose log is not
    libm's). Column k < m is the cosine of pair k, column m + k its sine."""
    m, n = bits.shape[1], normals.shape[1]
    for r in range(normals.shape[0]):
        for p in range(m):
            u2 = (np.float64(bits[r, p] & np.uint64(0xFFFFFFFF)) + 0.5) * (1.0 / 4294967296.0)
            radius = math.sqrt(-2.0 * log_u1[r, p])
            theta = 2.0 * np.pi * u2
            if p < n:
                normals[r, p] = radius * math.cos(theta)
            if m + p < n:
                normals[r, m + p] = radius * math.sin(theta)


# --- readings --------------------------------------------------------------------------------
@nb.njit(cache=True, inline="always", error_model="numpy")
def interp_scalar(x, xp, fp):
    """np.interp(x, xp, fp) for one value, computed as numpy computes it."""
    n = len(xp)
    if math.isnan(x):
        return x
    if x < xp[0]:
        return fp[0]
    if x >= xp[n - 1]:
        return fp[n - 1]
    j = 0
    while xp[j + 1] <= x:
        j += 1
    if xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    y = slope * (x - xp[j]) + fp[j]
    if math.isnan(y):
        y = slope * (x - xp[j + 1]) + fp[j + 1]
        if math.isnan(y) and fp[j] == fp[j + 1]:
            y = fp[j]
    return y


# _nrt is a private numba option, absent from numba's type stubs
@nb.njit(cache=True, error_model="numpy", _nrt=False, nogil=True)  # type: ignore[call-overload]
def readings(
    rows, dist, geom, noise, qpos, qvel, prev_velocity, cos_yaw, sin_yaw, ir, cam, acc, out
):
    """One step's readings of robots `rows`, as sensing.ir_distances, CameraModel.image and
    sensing.accelerometer compute them, written into out = (ranges, accel, image, pose, twist)
    at those rows. dist, geom (len(rows), 18): the rays' hits (8 IR, then 10 camera columns);
    noise (len(rows), 91); qpos, qvel, prev_velocity: by row; ir: IrModel, cam: CameraShading,
    acc: AccelModel."""
    ranges, accel, image, pose, twist = out
    table_d, table_raw, table_sd = ir.table_distance, ir.table_raw, ir.table_noise
    raw_rev, d_rev, max_range = ir.raw_reversed, ir.distance_reversed, ir.max_range
    tan_e, cos_e, floor_reach = cam.tan_elevation, cam.cos_elevation, cam.floor_reach
    geom_grey, geom_zrange, backing = cam.geom_grey, cam.geom_zrange, cam.backing_grey
    floor_grey, wall_height, cam_z = cam.floor_grey, cam.wall_height, cam.camera_z
    background, shading_length, pixel_noise = (
        cam.background_grey,
        cam.shading_length,
        cam.pixel_noise,
    )
    accel_noise, period, gravity = acc.noise, acc.period, acc.gravity
    for r in range(len(rows)):
        i = rows[r]
        for k in range(N_IR):  # IR: noise on the raw value, published as the distance
            d = dist[r, k] if dist[r, k] >= 0 else math.inf
            raw = interp_scalar(d, table_d, table_raw)
            noisy_raw = raw * (1.0 + interp_scalar(d, table_d, table_sd) * noise[r, k])
            noisy = interp_scalar(noisy_raw, raw_rev, d_rev)
            ranges[i, k] = np.float32(math.inf if d > max_range else noisy)
        for col in range(CAMERA_WIDTH):  # camera: one column ray shades its 8 pixels
            hit = dist[r, CAMERA_RAYS + col] >= 0
            s = dist[r, CAMERA_RAYS + col] if hit else math.inf
            g = max(geom[r, CAMERA_RAYS + col], 0)
            for row in range(CAMERA_HEIGHT):
                z = cam_z + s * tan_e[row, col]
                on_surface = z >= geom_zrange[g, 0] and z <= geom_zrange[g, 1]
                surface = geom_grey[g] if on_surface else backing
                reach_floor = floor_reach[row, col]
                sees_floor = reach_floor < s
                visible = hit and z <= wall_height
                grey = floor_grey if sees_floor else (surface if visible else background)
                reach = reach_floor if sees_floor else (s if visible else 0.0)
                shaded = grey / (1.0 + reach / cos_e[row, col] / shading_length)
                value = np.rint(
                    shaded + pixel_noise * noise[r, PIXEL_NOISE_COL + CAMERA_WIDTH * row + col]
                )
                image[i, row, col] = np.uint8(min(max(value, 0.0), 255.0))
        c, s = cos_yaw[r], sin_yaw[r]
        a0 = (qvel[i, 0] - prev_velocity[i, 0]) / period
        a1 = (qvel[i, 1] - prev_velocity[i, 1]) / period
        accel[i, 0] = c * a0 + s * a1 + accel_noise * noise[r, ACCEL_NOISE_COL]
        accel[i, 1] = -s * a0 + c * a1 + accel_noise * noise[r, ACCEL_NOISE_COL + 1]
        accel[i, 2] = gravity + accel_noise * noise[r, ACCEL_NOISE_COL + 2]
        for k in range(3):
            pose[i, k] = qpos[i, k]
        twist[i, 0] = c * qvel[i, 0] + s * qvel[i, 1]
        twist[i, 1] = qvel[i, 2]


# --- task rules ------------------------------------------------------------------------------
# _nrt is a private numba option, absent from numba's type stubs
@nb.njit(cache=True, error_model="numpy", _nrt=False, nogil=True)  # type: ignore[call-overload]
def task_flags(ids, xy, phase, visited_lap, rules, flags, passed, entering, arm):
    """The tests of one step's task rules for trials `ids` at xy (len(ids), 2), in the order
    TaskState.update applies them (a lap start makes the trial outbound for the later tests, a
    lap start forgets the lap's visits, reaching the top makes it return): per row, flags[r] =
    (lap start, top reached, home reached); passed (len(ids), doors behind), entering
    (len(ids), 4) and the nearest top junction `arm`. rules: TaskRules. Returns which of the
    tests held for any row: LAP_STARTED | PASSED_TURN | ENTERING_REWARD | TOP_REACHED |
    HOME_REACHED."""
    stem_x, half_width, lap_y = rules.stem_x, rules.half_width, rules.lap_y
    pass_distance, top_y, reward_radius = rules.pass_distance, rules.top_y, rules.reward_radius
    home, home_radius = rules.home, rules.home_radius
    centers, directions = rules.behind_centers, rules.behind_directions
    sites, t3_x = rules.reward_sites, rules.t3_x
    at, out, ret = rules.home_phase, rules.outbound_phase, rules.return_phase
    any_flags = 0
    for r in range(len(ids)):
        i = ids[r]
        x, y = xy[r, 0], xy[r, 1]
        p = phase[i]
        lap = p == at and abs(x - stem_x) < half_width and y > lap_y
        if lap:
            p = out
            any_flags |= LAP_STARTED
        for b in range(len(centers)):
            rel0, rel1 = x - centers[b, 0], y - centers[b, 1]
            along = rel0 * directions[b, 0] + rel1 * directions[b, 1]
            across = abs(rel0 * directions[b, 1] - rel1 * directions[b, 0])
            passed[r, b] = p != at and along > pass_distance and across < half_width
            if passed[r, b]:
                any_flags |= PASSED_TURN
        for a in range(len(sites)):
            dx, dy = x - sites[a, 0], y - sites[a, 1]
            inside = math.sqrt(dx * dx + dy * dy) < reward_radius
            entering[r, a] = inside and (lap or not visited_lap[i, a])
            if entering[r, a]:
                any_flags |= ENTERING_REWARD
        top = p == out and y > top_y
        nearest, gap = 0, abs(x - t3_x[0])
        for k in range(1, len(t3_x)):
            if abs(x - t3_x[k]) < gap:
                nearest, gap = k, abs(x - t3_x[k])
        arm[r] = nearest
        if top:
            p = ret
            any_flags |= TOP_REACHED
        dx, dy = x - home[0], y - home[1]
        at_home = p == ret and math.sqrt(dx * dx + dy * dy) < home_radius
        if at_home:
            any_flags |= HOME_REACHED
        flags[r, 0], flags[r, 1], flags[r, 2] = lap, top, at_home
    return any_flags


# --- per-step glue ---------------------------------------------------------------------------
# _nrt is a private numba option, absent from numba's type stubs
@nb.njit(cache=True, error_model="numpy", _nrt=False, nogil=True)  # type: ignore[call-overload]
def apply_command(rows, wheels, low, high, wheel_radius, axle, ctrl, qvel, prev_velocity):
    """BatchSimulator.step's command for rows `rows` of wheel speeds (N, 2): clipped to
    [low, high], the unicycle controls (linear, 0, angular) of robot.twist_from_wheel_speeds
    into ctrl, and the velocity before the step kept in prev_velocity. Returns False, writing
    nothing, if any of these rows' wheel speeds is not finite."""
    for r in range(len(rows)):
        i = rows[r]
        if not (math.isfinite(wheels[i, 0]) and math.isfinite(wheels[i, 1])):
            return False
    for r in range(len(rows)):
        i = rows[r]
        left = min(max(wheels[i, 0], low), high)
        right = min(max(wheels[i, 1], low), high)
        ctrl[i, 0] = wheel_radius * (left + right) / 2.0
        ctrl[i, 1] = 0.0
        ctrl[i, 2] = wheel_radius * (right - left) / axle
        prev_velocity[i, 0] = qvel[i, 0]
        prev_velocity[i, 1] = qvel[i, 1]
    return True


# _nrt is a private numba option, absent from numba's type stubs
@nb.njit(cache=True, error_model="numpy", _nrt=False, nogil=True)  # type: ignore[call-overload]
def move_doors(ids, xy, boxes, radius_sq, wanted, closed, steps, max_steps, done):
    """The end of TaskState.update for trials `ids` at xy (len(ids), 2): a trial at max_steps
    is done; a door opens at once and closes once the robot's disk (radius_sq = its radius
    squared) is clear of its box, boxes (doors, 4) = centre x, y and half sizes x, y, as
    maze.DoorBox.contains_disk tests it."""
    for r in range(len(ids)):
        i = ids[r]
        done[i] = done[i] or steps[i] >= max_steps
        x, y = xy[r, 0], xy[r, 1]
        for d in range(wanted.shape[1]):
            w, c = wanted[i, d], closed[i, d]
            if w and not c:
                a = abs(x - boxes[d, 0]) - boxes[d, 2]
                b = abs(y - boxes[d, 1]) - boxes[d, 3]
                # np.maximum(a, 0.0): NaN stays NaN
                dx = 0.0 if a < 0.0 else a
                dy = 0.0 if b < 0.0 else b
                c = not (dx * dx + dy * dy < radius_sq)
            closed[i, d] = c and w


# _nrt is a private numba option, absent from numba's type stubs
@nb.njit(cache=True, _nrt=False, nogil=True)  # type: ignore[call-overload]
def changed_rows(ids, closed, placed, out):
    """Rows of `ids` whose door state `closed` differs from the `placed` one, into out;
    returns how many."""
    count = 0
    for r in range(len(ids)):
        i = ids[r]
        for d in range(closed.shape[1]):
            if closed[i, d] != placed[i, d]:
                out[count] = i
                count += 1
                break
    return count


# _nrt is a private numba option, absent from numba's type stubs
@nb.njit(cache=True, _nrt=False, nogil=True)  # type: ignore[call-overload]
def counter_uniforms_of_rows(rows, seed, step, channel_key, bits, u1):
    """counter_bits(seed[rows], step[rows], channel, m) into bits (len(rows), m) and the
    uniforms of their upper halves, as sensing.counter_normal computes them, into u1."""
    for r in range(len(rows)):
        i = rows[r]
        key = _splitmix64(np.uint64(seed[i]) * np.uint64(0x632BE59BD9B4E019))
        key = _splitmix64(key ^ (np.uint64(step[i]) + np.uint64(1)))
        key = _splitmix64(key ^ channel_key)
        for k in range(bits.shape[1]):
            h = _splitmix64(key + np.uint64(k) * np.uint64(0xD1B54A32D192ED03))
            bits[r, k] = h
            u1[r, k] = (np.float64(h >> np.uint64(32)) + 0.5) * (1.0 / 4294967296.0)
