"""MJCF of the maze world and the e-puck, generated from the maze description.

The e-puck moves on three planar joints (x, y, yaw). Its differential drive acts through
velocity actuators on a site in its own frame: the forward speed r (wl + wr) / 2 and turn rate
r (wr - wl) / axle follow the commanded wheel speeds, and the lateral speed is held at zero, as
wheels that do not skid. (Wheel-floor friction contacts at 16 ms substeps creep and gain energy
in MuJoCo, so the no-slip rolling constraint is imposed this way instead.) Collisions are real:
the chassis, a sphere as wide as the e-puck, touches walls and doors, and the drive's force
limits let a wall stop it. Static geometry never collides with itself.

Doors are static boxes of the world, closed as compiled. A batch opens one per simulation by
clearing its collision bits and moving it to OPEN_DOOR_GROUP, which the sensors' rays leave
out (`door_state_fields`); static geometry costs MuJoCo far less per step than 20 mocap bodies.
"""

from __future__ import annotations

from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

import mujoco
import numpy as np

from . import robot
from .maze import DEFAULT_MAZE, Box, Maze

# contype/conaffinity bits: the robot collides with walls and doors, nothing else collides
_ROBOT, _WALL = 1, 1
# Drive gains: stiff, like the e-puck's stepper motors (time constant m / kv = 10 ms); the
# force limits are what two wheels can push (about 1.5 N each): forward 3 N, and a turning
# torque of 2 x 1.5 N x half the axle, enough to turn while scraping a wall, while a wall
# still stops the robot.
DRIVE_KV, DRIVE_FORCE = 15.0, 3.0
TURN_KV, TURN_TORQUE = 0.008, 0.078
# geom groups: 0 = what the sensor rays test, 1 = the robot, 2 = markers and the floor (the
# rays are horizontal; the camera's floor pixels are shaded from geometry, see sensing.py)
SENSED_GROUP, ROBOT_GROUP, MARKER_GROUP = 0, 1, 2
OPEN_DOOR_GROUP = 3  # geom group of an open door: not sensed, not drawn with the walls


@dataclass(frozen=True)
class PhysicsSettings:
    """How MuJoCo integrates a control period: `substeps` steps of CONTROL_PERIOD / substeps."""

    substeps: int = 4
    integrator: str = "implicitfast"
    solver: str = "Newton"
    iterations: int = 100
    ls_iterations: int = 50
    midphase: bool = False  # the BVH over the world's boxes, before narrow-phase collision

    @property
    def timestep(self) -> float:
        return robot.CONTROL_PERIOD / self.substeps


# The cheapest settings whose oracle laps stay within 2 mm and 1 degree of the 1 ms reference on
# every route, wall contacts staying physical (test_performance.py; `tmaze bench` reports the
# error): 3 substeps miss by 10 mm, 2 by 16 mm (the drive's 10 ms time constant needs steps of
# at most 16 ms), Euler misses at any step (it treats the velocity servos explicitly), implicit
# equals implicitfast at a higher cost, and the solvers cost the same within noise. One sphere
# against 45 boxes collides 8 % faster without the midphase BVH, finding the same contacts (the
# same trajectories bit for bit, tested).
PHYSICS = PhysicsSettings()
REFERENCE_PHYSICS = PhysicsSettings(substeps=round(robot.CONTROL_PERIOD / 0.001))  # 1 ms steps


def _grey(value: int) -> str:
    g = value / 255
    return f"{g:.4f} {g:.4f} {g:.4f} 1"


def _box_geom(box: Box, grey: int, contype: int, conaffinity: int) -> str:
    p = f'pos="{box.center[0]:.6f} {box.center[1]:.6f} {box.center[2]:.6f}" '
    return (
        f"<geom name={quoteattr(box.name)} type='box' {p}"
        f'size="{box.half[0]:.6f} {box.half[1]:.6f} {box.half[2]:.6f}" rgba="{_grey(grey)}" '
        f'contype="{contype}" conaffinity="{conaffinity}" group="{SENSED_GROUP}"/>'
    )


def _robot_xml() -> str:
    """The e-puck on three planar joints, driven through its own frame (see module docstring)."""
    axle, radius = robot.AXLE_LENGTH / 2, robot.WHEEL_RADIUS
    return f"""
    <body name="epuck" pos="0 0 0">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <joint name="yaw" type="hinge" axis="0 0 1"/>
      <geom name="chassis" type="sphere" size="{robot.BODY_RADIUS}" pos="0 0 0.03"
            mass="{robot.BODY_MASS}" contype="{_ROBOT}" conaffinity="0" friction="0.1 0.005 0.0001"
            group="{ROBOT_GROUP}" rgba="0.2 0.7 0.3 1"/>
      <geom name="left_wheel" type="cylinder" size="{robot.WHEEL_RADIUS} 0.003" zaxis="0 1 0"
            pos="0 {axle} {radius}" mass="0" contype="0" conaffinity="0"
            group="{MARKER_GROUP}" rgba="0.1 0.1 0.1 1"/>
      <geom name="right_wheel" type="cylinder" size="{robot.WHEEL_RADIUS} 0.003" zaxis="0 1 0"
            pos="0 {-axle} {radius}" mass="0" contype="0" conaffinity="0"
            group="{MARKER_GROUP}" rgba="0.1 0.1 0.1 1"/>
      <site name="base" pos="0 0 0"/>
    </body>"""


def maze_mjcf(
    maze: Maze = DEFAULT_MAZE, physics: PhysicsSettings = PHYSICS, scenery: bool = True
) -> str:
    """The MJCF text of the world: floor, walls, landmark panels, doors, home, rewards, robot.

    scenery=False leaves out the floor and the panels, which collide with nothing: the model to
    step (every static geom costs MuJoCo's kinematics and broad phase each substep), the
    trajectories the same."""
    s = maze.spec
    walls = "\n    ".join(_box_geom(w, s.wall_grey, 0, _WALL) for w in maze.walls)
    panels = "\n    ".join(
        _box_geom(p, lm.grey, 0, 0) for p, lm in zip(maze.panels, s.landmarks, strict=True)
    )
    floor = (
        f'<geom name="floor" type="plane" pos="{s.size[0] / 2} {s.size[1] / 2} 0" '
        f'size="{s.size[0] / 2 + 0.1} {s.size[1] / 2 + 0.1} 0.1" rgba="{_grey(s.floor_grey)}" '
        f'contype="0" conaffinity="0" group="{MARKER_GROUP}"/>'
    )
    if not scenery:
        panels = floor = ""
    doors = "\n    ".join(_box_geom(d, s.door_grey, 0, _WALL) for d in maze.doors)
    markers = "\n    ".join(
        [
            f'<site name="home" pos="{s.home[0]} {s.home[1]} 0.001" size="0.02" '
            f'rgba="0 0 0 1" group="{MARKER_GROUP}"/>',
            *(
                f'<site name="reward{k + 1}" pos="{x} {y} 0.001" size="0.06 0.001" type="cylinder" '
                f'rgba="1 0 0 0.3" group="{MARKER_GROUP}"/>'
                for k, (x, y) in enumerate(s.rewards)
            ),
        ]
    )
    cx, cy = s.size[0] / 2, s.size[1] / 2
    return f"""<mujoco model="tmaze">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{physics.timestep!r}" integrator="{physics.integrator}"
          solver="{physics.solver}" iterations="{physics.iterations}"
          ls_iterations="{physics.ls_iterations}" gravity="0 0 -{robot.GRAVITY}"
          cone="pyramidal" jacobian="dense">
    <flag energy="disable" midphase="{"enable" if physics.midphase else "disable"}"/>
  </option>
  <size memory="2M"/>
  <default>
    <geom solref="0.032 1" solimp="0.95 0.99 0.001"/>
  </default>
  <worldbody>
    <light pos="{cx} {cy} 3" dir="0 0 -1" directional="true"/>
    {floor}
    {walls}
    {panels}
    {markers}
    {doors}
    {_robot_xml()}
  </worldbody>
  <actuator>
    <!-- body-frame drive: forward speed and turn rate follow the wheels; lateral speed is held
         at zero (wheels do not skid sideways); force limits let walls win -->
    <velocity name="drive_forward" site="base" gear="1 0 0 0 0 0" kv="{DRIVE_KV}"
              forcerange="-{DRIVE_FORCE} {DRIVE_FORCE}"/>
    <velocity name="drive_lateral" site="base" gear="0 1 0 0 0 0" kv="{DRIVE_KV}"
              forcerange="-{DRIVE_FORCE} {DRIVE_FORCE}"/>
    <velocity name="drive_turn" site="base" gear="0 0 0 0 0 1" kv="{TURN_KV}"
              forcerange="-{TURN_TORQUE} {TURN_TORQUE}"/>
  </actuator>
</mujoco>
"""


def build_model(
    maze: Maze = DEFAULT_MAZE, physics: PhysicsSettings = PHYSICS, scenery: bool = True
) -> mujoco.MjModel:
    """Compile the world (see maze_mjcf); raises mujoco's ValueError with MuJoCo's message on a
    bad model."""
    return mujoco.MjModel.from_xml_string(maze_mjcf(maze, physics, scenery))


def door_state(closed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-simulation (conaffinity, group) of door geoms from a (N, doors) closed mask."""
    return (
        np.where(closed, _WALL, 0).astype(np.int32),
        np.where(closed, SENSED_GROUP, OPEN_DOOR_GROUP).astype(np.int32),
    )
