"""N independent trials of the task stepped together on all cores.

    sim = BatchSimulator(n=250, max_steps=5000)
    obs = sim.reset(seeds)                 # (N,) trial seeds
    while not sim.done.all():
        obs = sim.step(wheel_speeds)       # (N, 2) rad/s; finished trials are left alone

Each control step runs the physics substeps of `mjcf.PHYSICS` (4 of 16 ms) on
`mujoco.batch.Batch` for the trials still running, then casts their sensor rays in one batched
call and applies the task's rules.
A trial's results depend only on its seed and its commands: not on N, on the thread count or
on which trials share the batch (MuJoCo's batch is bit-identical to a loop over one MjData,
and noise is counter-based). A single trial is N = 1 of the same code.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco.batch import Batch

from . import libm, robot
from .events import RowEvents
from .kernels import (
    AccelModel,
    CameraShading,
    IrModel,
    RayGrid,
    apply_command,
    changed_rows,
    readings,
)
from .maze import DEFAULT_MAZE, Maze
from .mjcf import PHYSICS, SENSED_GROUP, PhysicsSettings, build_model, door_state
from .sensing import (
    BACKGROUND_GREY,
    CH_HOME,
    CH_START,
    SHADING_LENGTH,
    CameraModel,
    RayLayout,
    counter_uniform,
    sensor_noise_of_rows,
)
from .task import DoorLogic, Phase, TaskState
from .task_config import TIMEOUT_STEPS, TaskConfig

DEFAULT_TASK = TaskConfig()

START_JITTER_XY = 0.005  # m, uniform in +-
START_JITTER_YAW = 0.05  # rad, uniform in +-


@dataclass
class Readings:
    """What the robot's sensors read at one control step, per trial (as the ROS messages carry
    them): IR distances (N, 8) float32 m (+inf: nothing in range), accelerometer (N, 3) m/s^2,
    camera (N, 8, 10) uint8; plus ground truth: pose (N, 3) x, y, yaw and twist (N, 2) v, w."""

    ranges: np.ndarray
    accel: np.ndarray
    image: np.ndarray
    pose: np.ndarray
    twist: np.ndarray


class BatchSimulator:
    """See module docstring. `nthread=0` uses every core."""

    def __init__(
        self,
        n: int,
        max_steps: int = TIMEOUT_STEPS,
        maze: Maze = DEFAULT_MAZE,
        nthread: int = 0,
        physics: PhysicsSettings = PHYSICS,
        task: TaskConfig = DEFAULT_TASK,
    ) -> None:
        self.n = n
        self.maze = maze
        self.physics = physics
        self.task_config = task
        # the model stepped lacks the scenery the sensors see (panels, floor); rays and the camera
        # read it from the whole scene
        self.model = build_model(maze, physics, scenery=False)
        self.scene = build_model(maze, physics)
        self.batch = Batch(self.model, nsim=n, nthread=nthread)
        self._qpos = self.batch.bind("qpos")
        self._qvel = self.batch.bind("qvel")
        self._ctrl = self.batch.bind("ctrl")
        self.rays = RayLayout()
        self.camera = self._camera_model()
        # doors open and close per simulation through their collision bits and geom group
        self._door_geoms = np.array([self.model.geom(d).id for d in maze.door_names])
        self.ray_grid = self._ray_grid()
        ir_noise = robot.IR_TABLE_NOISE * task.ir_noise_scale
        ir_model = IrModel(
            table_distance=np.ascontiguousarray(robot.IR_TABLE_DISTANCE),
            table_raw=np.ascontiguousarray(robot.IR_TABLE_RAW),
            table_noise=np.ascontiguousarray(ir_noise),
            raw_reversed=np.ascontiguousarray(robot.IR_TABLE_RAW[::-1]),
            distance_reversed=np.ascontiguousarray(robot.IR_TABLE_DISTANCE[::-1]),
            max_range=robot.IR_MAX_RANGE,
        )
        cam = self.camera
        shading = CameraShading(
            tan_elevation=np.ascontiguousarray(cam.tan_elevation[0]),
            cos_elevation=cam.cos_elevation,
            floor_reach=np.ascontiguousarray(cam.floor_reach[0]),
            geom_grey=cam.geom_grey,
            geom_zrange=cam.geom_zrange,
            backing_grey=float(cam.backing_grey),
            floor_grey=float(cam.floor_grey),
            wall_height=float(cam.wall_height),
            camera_z=float(robot.CAMERA_POSITION[2]),
            background_grey=BACKGROUND_GREY,
            shading_length=SHADING_LENGTH,
            pixel_noise=float(task.pixel_noise),
        )
        accel_model = AccelModel(float(task.accel_noise), robot.CONTROL_PERIOD, robot.GRAVITY)
        # what kernels.readings reads after the rays, built once
        self._sensor_models = (ir_model, shading, accel_model)
        # IR rays look no further than the sensors' range: beyond it they read +inf
        self._ray_cutoffs = np.r_[
            np.full(self.rays.n_ir, robot.IR_MAX_RANGE),
            np.full(len(self.rays.origins) - self.rays.n_ir, np.inf),
        ]
        self._door_conaffinity = self.batch.expand("geom_conaffinity")
        self._door_group = self.batch.expand("geom_group")
        self._doors_placed = np.ones((n, len(self._door_geoms)), bool)  # closed, as compiled
        self.logic = DoorLogic(maze, task.door_set)
        self.task = TaskState(n, self.logic, max_steps, task)
        self.seeds = np.zeros(n, np.int64)
        self._prev_velocity = np.zeros((n, 2))
        # allocated once, refilled in place by every reset and step
        self.readings: Readings = self._empty_readings()
        self._warm_kernels()

    def _camera_model(self) -> CameraModel:
        m, s = self.scene, self.maze.spec
        grey = m.geom_rgba[:, 0] * 255.0
        zrange = np.tile([0.0, s.wall_height], (m.ngeom, 1))
        for p in self.maze.panels:
            zrange[m.geom(p.name).id] = (p.center[2] - p.half[2], p.center[2] + p.half[2])
        return CameraModel(grey, zrange, s.wall_grey, s.floor_grey, s.wall_height)

    def _warm_kernels(self) -> None:
        """Run the compiled kernels once on no rows: a process loads (or, on a fresh install,
        compiles, about 5 s) them here rather than inside its first timed step."""
        none = np.empty(0, np.int64)
        self.start_pose(none)
        self._sense(none)
        self.task.update(none, np.empty((0, 2)))

    def _ray_grid(self) -> RayGrid:
        """The geoms the sensors see (group SENSED_GROUP, static, doors while closed), filed for
        the ray kernel; mj_ray on the scene gives the same numbers."""
        m = self.scene
        data = mujoco.MjData(m)
        mujoco.mj_kinematics(m, data)
        sensed = np.flatnonzero(m.geom_group == SENSED_GROUP)
        if (m.geom_bodyid[sensed] != 0).any():
            raise ValueError("sensed geoms must be static")
        door_of = {m.geom(name).id: k for k, name in enumerate(self.maze.door_names)}
        doors = np.array([door_of.get(int(g), -1) for g in sensed])
        return RayGrid(sensed, doors, data.geom_xpos, data.geom_xmat, m.geom_size)

    # --- state -----------------------------------------------------------------------------
    @property
    def pose(self) -> np.ndarray:
        """(N, 3) x, y, yaw."""
        return self._qpos.copy()

    @property
    def done(self) -> np.ndarray:
        return self.task.done.copy()

    @property
    def active(self) -> np.ndarray:
        return np.flatnonzero(~self.task.done)

    def start_pose(self, seeds: np.ndarray) -> np.ndarray:
        """Home, facing north, with a small seeded jitter."""
        u = counter_uniform(seeds, np.full(len(seeds), -1), CH_START, 3) * 2 - 1
        hx, hy = self.maze.spec.home
        return np.column_stack(
            [
                hx + START_JITTER_XY * u[:, 0],
                hy + START_JITTER_XY * u[:, 1],
                np.pi / 2 + START_JITTER_YAW * u[:, 2],
            ]
        )

    def reset(self, seeds: np.ndarray, ids: np.ndarray | None = None) -> Readings:
        """Start new trials with these seeds (all trials, or `ids`); returns step-0 readings."""
        ids = np.arange(self.n) if ids is None else np.asarray(ids)
        seeds = np.asarray(seeds, np.int64).reshape(-1)
        if len(seeds) != len(ids):
            raise ValueError(
                f"reset needs one seed per trial: {len(ids)} trials, {len(seeds)} seeds"
            )
        self.batch.reset(ids, stage=mujoco.mjtStage.mjSTAGE_NONE.value)
        self.seeds[ids] = seeds
        self._qpos[ids] = self.start_pose(seeds)
        self._qvel[ids] = 0.0
        self._ctrl[ids] = 0.0
        self._prev_velocity[ids] = 0.0
        self.task.reset(ids)
        self._place_doors(ids)
        self._sense(ids)
        return self.readings

    def step(
        self, wheel_speeds: np.ndarray, ids: np.ndarray | None = None
    ) -> tuple[Readings, RowEvents]:
        """Advance every running trial by one control step under wheel speeds (N, 2) rad/s
        (rows of finished trials are ignored); returns the new readings and task events.
        `ids`, if given, must be `active` (the caller's copy of it, saving its recomputation)."""
        ids = self.active if ids is None else ids
        if ids.size == 0:
            return self.readings, []
        w = np.ascontiguousarray(wheel_speeds, np.float64)
        if w.shape != (self.n, 2):
            raise ValueError(f"wheel speeds must have shape ({self.n}, 2), got {w.shape}")
        rows = np.asarray(ids, np.int64)
        # clip, twist and the three controls, and the velocity before the step, in one pass
        low, high = robot.WHEEL_SPEED_MIN, robot.WHEEL_SPEED_MAX
        qvel, prev = self._qvel, self._prev_velocity
        radius, axle = robot.WHEEL_RADIUS, robot.AXLE_LENGTH
        if not apply_command(rows, w, low, high, radius, axle, self._ctrl, qvel, prev):
            raise ValueError("wheel speeds must be finite")
        # every simulation running (sorted unique ids): None spares the batch's id checks
        self.batch.step(None if len(rows) == self.n else rows, nstep=self.physics.substeps)
        if self.task_config.home_rule == "redraw":
            was_home = self.task.phase[rows] == Phase.HOME
            events = self.task.update(rows, self._qpos[rows, :2])
            self._redraw_at_home(rows[~was_home & (self.task.phase[rows] == Phase.HOME)])
        else:
            events = self.task.update(rows, self._qpos[rows, :2])
        self._place_doors(rows)
        self._sense(rows)
        return self.readings, events

    def home_pose(self, seeds: np.ndarray, steps: np.ndarray) -> np.ndarray:
        """Home again under the "redraw" rule: within home_jitter of home, facing north within
        home_heading_deg, drawn from (trial seed, step), so a trial stays a function of its seed."""
        t = self.task_config
        u = counter_uniform(seeds, steps, CH_HOME, 3) * 2 - 1
        hx, hy = self.maze.spec.home
        return np.column_stack(
            [
                hx + t.home_jitter * u[:, 0],
                hy + t.home_jitter * u[:, 1],
                np.pi / 2 + np.deg2rad(t.home_heading_deg) * u[:, 2],
            ]
        )

    def _redraw_at_home(self, rows: np.ndarray) -> None:
        """Place rows that just got home at a freshly drawn home pose, at rest."""
        if rows.size == 0:
            return
        self._qpos[rows] = self.home_pose(self.seeds[rows], self.task.steps[rows])
        self._qvel[rows] = 0.0
        self._prev_velocity[rows] = 0.0

    # --- internals -------------------------------------------------------------------------
    def _place_doors(self, ids: np.ndarray) -> None:
        """Give the doors of rows `ids` their task state, in the rows whose doors changed."""
        ids = np.asarray(ids, np.int64)
        changed = np.empty(len(ids), np.int64)
        count = changed_rows(ids, self.task.door_closed, self._doors_placed, changed)
        if count == 0:
            return
        ids = changed[:count]
        closed = self.task.door_closed[ids]
        self._doors_placed[ids] = closed
        conaffinity, group = door_state(closed)
        rows = self._door_conaffinity[ids]
        rows[:, self._door_geoms] = conaffinity
        self._door_conaffinity[ids] = rows
        rows = self._door_group[ids]
        rows[:, self._door_geoms] = group
        self._door_group[ids] = rows

    def _empty_readings(self) -> Readings:
        n = self.n
        return Readings(
            ranges=np.full((n, robot.N_IR), np.inf, np.float32),
            accel=np.zeros((n, robot.N_ACCEL)),
            image=np.zeros((n, robot.CAMERA_HEIGHT, robot.CAMERA_WIDTH), np.uint8),
            pose=np.zeros((n, 3)),
            twist=np.zeros((n, 2)),
        )

    def _sense(self, ids: np.ndarray) -> None:
        pose = self._qpos[ids]
        c, s = libm.cos(pose[:, 2]), libm.sin(pose[:, 2])
        dist, geom = self.ray_grid.cast(
            pose,
            c,
            s,
            ids,
            self.rays.origins,
            self.rays.directions,
            self._ray_cutoffs,
            self.task.door_closed,
        )
        noise = sensor_noise_of_rows(np.asarray(ids, np.int64), self.seeds, self.task.steps)
        r = self.readings
        out = (r.ranges, r.accel, r.image, r.pose, r.twist)
        qpos, qvel, prev = self._qpos, self._qvel, self._prev_velocity
        readings(ids, dist, geom, noise, qpos, qvel, prev, c, s, *self._sensor_models, out)
