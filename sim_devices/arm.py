"""The physical arm in PyBullet: table, grip-changing station, a 1-DOF carriage, a lift, two fingers.

DIRECT mode always; GUI only when asked *and* a DISPLAY exists (``p.GUI`` without one kills the
interpreter, uncatchably). The URDF is generated here. Each object class has its own body, made once with
its collision shape (shapes are reused, never recreated: recreating leaks); a reset restores a saved
physics state, which costs microseconds.

The grasp is judged by the physics: the fingers close until they are blocked or reach the end of their
stroke, the hand lifts, and the grasp holds if both fingers touch the object and the object rose with
the hand.
"""

from __future__ import annotations

import contextlib
import os
import random
import struct
import tempfile
import zlib
from pathlib import Path

import numpy as np

from gripdrive.task import TaskSpec

from ._quiet import quiet_stdio
from .backend import GraspReport

with quiet_stdio():  # pybullet prints its build time to fd 1 on import, which would break --json output
    import pybullet as p
    from pybullet_utils.bullet_client import BulletClient

FINGER_THICK = 0.010  # m, along y
FINGER_DEPTH = 0.020  # m, along x
FINGER_LENGTH = 0.075  # m, along z
OBJECT_DEPTH = 0.030
OBJECT_HEIGHT = 0.060
OBJECT_MASS = 0.05  # kg
WRIST_Z = 0.095  # wrist height above the table top when lowered
LIFT_M = 0.05
CARRIAGE_GAIN = 0.3  # position gain: the default (0.1) creeps into the target instead of arriving


def _urdf(max_half_opening: float, travel: float) -> str:
    """The arm: world-fixed base, carriage (x), lift (z), left and right finger (±y)."""
    fz = -FINGER_LENGTH / 2
    finger_geom = f'<box size="{FINGER_DEPTH} {FINGER_THICK} {FINGER_LENGTH}"/>'

    def finger(name: str, sign: int, colour: str) -> str:
        return f"""
  <link name="{name}">
    <inertial><origin xyz="0 0 {fz}"/><mass value="0.05"/>
      <inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 {sign * FINGER_THICK / 2} {fz}"/><geometry>{finger_geom}</geometry>
      <material name="{colour}"/></visual>
    <collision><origin xyz="0 {sign * FINGER_THICK / 2} {fz}"/><geometry>{finger_geom}</geometry></collision>
  </link>
  <joint name="{name}_joint" type="prismatic">
    <parent link="wrist"/><child link="{name}"/><axis xyz="0 {sign} 0"/>
    <limit lower="0" upper="{max_half_opening}" effort="40" velocity="0.5"/>
  </joint>"""

    return f"""<?xml version="1.0"?>
<robot name="gripdrive_arm">
  <material name="grey"><color rgba="0.5 0.5 0.55 1"/></material>
  <material name="blue"><color rgba="0.2 0.35 0.8 1"/></material>
  <material name="orange"><color rgba="0.95 0.55 0.1 1"/></material>
  <link name="base"><inertial><mass value="0"/><inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <!-- visual only (no collision, no mass): the gantry the carriage runs on, so a picture shows what holds
         the hand up -->
    <visual><origin xyz="{travel / 2} 0 0.135"/><geometry><box size="{travel + 0.12} 0.02 0.02"/></geometry>
      <material name="grey"/></visual>
    <visual><origin xyz="-0.05 0 {0.135 / 2 - WRIST_Z / 2}"/><geometry>
      <box size="0.02 0.02 {0.135 + WRIST_Z}"/></geometry><material name="grey"/></visual>
    <visual><origin xyz="{travel + 0.05} 0 {0.135 / 2 - WRIST_Z / 2}"/><geometry>
      <box size="0.02 0.02 {0.135 + WRIST_Z}"/></geometry><material name="grey"/></visual>
  </link>
  <link name="carriage">
    <inertial><mass value="1.0"/><inertia ixx="1e-3" iyy="1e-3" izz="1e-3" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.105"/><geometry><box size="0.06 0.06 0.05"/></geometry>
      <material name="grey"/></visual>
  </link>
  <joint name="carriage_joint" type="prismatic">
    <parent link="base"/><child link="carriage"/><axis xyz="1 0 0"/>
    <limit lower="-0.01" upper="{travel + 0.01}" effort="200" velocity="1.5"/>
  </joint>
  <link name="wrist">
    <inertial><mass value="0.3"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.005"/><geometry><box size="0.03 {2 * max_half_opening + 0.03} 0.01"/>
      </geometry><material name="blue"/></visual>
    <visual><origin xyz="0 0 0.05"/><geometry><box size="0.012 0.012 0.09"/></geometry>
      <material name="grey"/></visual>
  </link>
  <joint name="lift_joint" type="prismatic">
    <parent link="carriage"/><child link="wrist"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="{LIFT_M + 0.02}" effort="100" velocity="0.5"/>
  </joint>
  {finger("finger_left", 1, "orange")}
  {finger("finger_right", -1, "orange")}
</robot>
"""


class SimArm:
    """The arm and its world. One PyBullet client per instance (no global state)."""

    def __init__(self, spec: TaskSpec | None = None, seed: int = 0, gui: bool = False,
                 physics_hz: int = 240, tick_s: float = 0.1, travel_m: float = 0.5,
                 placement_jitter_m: float = 0.002) -> None:
        self.spec = spec or TaskSpec()
        self.rng = random.Random(seed)
        self.physics_hz = physics_hz
        self.substeps = max(1, round(tick_s * physics_hz))
        self.travel_m = travel_m
        self.jitter_m = placement_jitter_m
        self.physics_steps = 0
        mode = p.GUI if gui and os.environ.get("DISPLAY") else p.DIRECT
        with quiet_stdio():  # and "argv[0]=" on connect
            self.sim = BulletClient(connection_mode=mode)
        self.sim.setGravity(0, 0, -9.81)
        self.sim.setTimeStep(1.0 / physics_hz)
        self.sim.setPhysicsEngineParameter(deterministicOverlappingPairs=1, numSolverIterations=20)
        self._build()
        self.object_class = 0
        self.position = 0
        self.grip: int | None = None

    # ----- construction ---------------------------------------------------------------------------------
    def _build(self) -> None:
        sim = self.sim
        table_half = [0.45, 0.30, 0.025]
        table_col = sim.createCollisionShape(p.GEOM_BOX, halfExtents=table_half)
        table_vis = sim.createVisualShape(p.GEOM_BOX, halfExtents=table_half, rgbaColor=[0.6, 0.45, 0.3, 1])
        self.table = sim.createMultiBody(0, table_col, table_vis, [self.travel_m / 2, 0, -0.025])
        station_vis = sim.createVisualShape(p.GEOM_BOX, halfExtents=[0.04, 0.08, 0.002],
                                            rgbaColor=[0.2, 0.7, 0.3, 1])
        self.station = sim.createMultiBody(0, -1, station_vis, [0, 0, 0.002])
        max_half = max(self.spec.grip_widths_mm) / 2000 + 0.005
        with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as f:
            f.write(_urdf(max_half, self.travel_m))
            urdf_path = f.name
        try:
            self.arm = sim.loadURDF(urdf_path, [0, 0, WRIST_Z - 0.0], useFixedBase=True)
        finally:
            Path(urdf_path).unlink(missing_ok=True)
        joints = {sim.getJointInfo(self.arm, j)[1].decode(): j for j in range(sim.getNumJoints(self.arm))}
        self.j_carriage, self.j_lift = joints["carriage_joint"], joints["lift_joint"]
        self.j_left, self.j_right = joints["finger_left_joint"], joints["finger_right_joint"]
        for link in (self.j_left, self.j_right):
            sim.changeDynamics(self.arm, link, lateralFriction=1.5, spinningFriction=0.01)
        # One body per object class; parked off the table until placed.
        self.objects: list[int] = []
        for i, size_mm in enumerate(self.spec.object_sizes_mm):
            half = [OBJECT_DEPTH / 2, size_mm / 2000, OBJECT_HEIGHT / 2]
            col = sim.createCollisionShape(p.GEOM_BOX, halfExtents=half)
            vis = sim.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=[0.85, 0.1, 0.1, 1])
            body = sim.createMultiBody(OBJECT_MASS, col, vis, self._parking(i))
            sim.changeDynamics(body, -1, lateralFriction=1.0)
            self.objects.append(body)
        self._home_targets()
        self._settle(self.substeps)
        self._base_state = sim.saveState()
        self._snapshots: dict[int, int] = {}

    def _parking(self, i: int) -> list[float]:
        return [self.travel_m / 2 + 2.0, 2.0 + i, OBJECT_HEIGHT / 2]

    def _object_home(self) -> list[float]:
        return [self.travel_m, 0.0, OBJECT_HEIGHT / 2 + 1e-4]

    # ----- episode control ------------------------------------------------------------------------------
    def reset(self, object_class: int) -> None:
        """Place ``object_class`` at the object location, arm at the station, hand open, no grip."""
        if not 0 <= object_class < len(self.objects):
            raise ValueError(f"object_class {object_class} outside 0..{len(self.objects) - 1}")
        sim = self.sim
        if object_class not in self._snapshots:
            sim.restoreState(self._base_state)
            self._home_targets()  # restoreState keeps the motors' last goals, not the saved ones
            for i, body in enumerate(self.objects):
                pos = self._object_home() if i == object_class else self._parking(i)
                sim.resetBasePositionAndOrientation(body, pos, [0, 0, 0, 1])
            self._settle(self.substeps)
            self._snapshots[object_class] = sim.saveState()
        sim.restoreState(self._snapshots[object_class])
        if self.jitter_m:
            pos = self._object_home()
            pos[1] += self.rng.uniform(-self.jitter_m, self.jitter_m)
            sim.resetBasePositionAndOrientation(self.objects[object_class], pos, [0, 0, 0, 1])
        self._hold_targets()
        self.object_class, self.position, self.grip = object_class, 0, None

    def _home_targets(self) -> None:
        sim = self.sim
        sim.setJointMotorControl2(self.arm, self.j_carriage, p.POSITION_CONTROL, targetPosition=0.0, force=200,
                                  maxVelocity=1.5)
        sim.setJointMotorControl2(self.arm, self.j_lift, p.POSITION_CONTROL, targetPosition=0.0, force=100,
                                  maxVelocity=0.3)
        self._set_fingers(max(self.spec.grip_widths_mm) / 2000, force=40)

    def _hold_targets(self) -> None:
        """After a restore, re-issue the motor targets of that state (restoreState keeps no motor goals)."""
        sim = self.sim
        for j, force in ((self.j_carriage, 200), (self.j_lift, 100)):
            sim.setJointMotorControl2(self.arm, j, p.POSITION_CONTROL,
                                      targetPosition=sim.getJointState(self.arm, j)[0], force=force)
        self._set_fingers(sim.getJointState(self.arm, self.j_left)[0], force=40)

    # ----- motion ---------------------------------------------------------------------------------------
    def select_grip(self, grip: int) -> None:
        """Open the fingers to the grip's preset width (at the station)."""
        self.grip = grip
        half = self.spec.grip_widths_mm[grip] / 2000
        self._set_fingers(half, force=40)
        self._settle(self.substeps)

    def move_to(self, position: int) -> None:
        """Drive the carriage to a position 0..K, one tick of physics (more if it has not arrived)."""
        position = max(0, min(self.spec.positions, position))
        target = self.travel_m * position / self.spec.positions
        self.sim.setJointMotorControl2(self.arm, self.j_carriage, p.POSITION_CONTROL, targetPosition=target,
                                       force=200, maxVelocity=1.5, positionGain=CARRIAGE_GAIN, velocityGain=1.0)
        self._settle(self.substeps)  # one tick of physical time: the physics keeps pace with the loop
        self.position = position

    def grasp(self) -> GraspReport:
        """Close to the end of the grip's stroke (force-limited), lift, and judge by contacts and height."""
        if self.grip is None:
            return GraspReport(False, False, False, 0.0)
        closed_half = max(0.0, (self.spec.grip_widths_mm[self.grip] - self.spec.grip_stroke_mm) / 2000)
        self._set_fingers(closed_half, force=20, velocity=0.3)
        self._settle(self.substeps * 2)
        body = self.objects[self.object_class]
        z0 = self.sim.getBasePositionAndOrientation(body)[0][2]
        self.sim.setJointMotorControl2(self.arm, self.j_lift, p.POSITION_CONTROL, targetPosition=LIFT_M,
                                       force=100, maxVelocity=0.3)
        self._settle(self.substeps * 2)
        rise = self.sim.getBasePositionAndOrientation(body)[0][2] - z0
        left, right = self.finger_contacts()
        return GraspReport(left and right and rise > LIFT_M * 0.6, left, right, rise)

    def release(self) -> None:
        """Lower, open to the grip's width (or fully), and lift clear."""
        self.sim.setJointMotorControl2(self.arm, self.j_lift, p.POSITION_CONTROL, targetPosition=0.0,
                                       force=100, maxVelocity=0.3)
        self._settle(self.substeps * 2)
        width = self.spec.grip_widths_mm[self.grip] if self.grip is not None else max(self.spec.grip_widths_mm)
        self._set_fingers(width / 2000, force=40)
        self._settle(self.substeps)

    def stop(self) -> None:
        """Hold every joint where it is."""
        self._hold_targets()

    # ----- sensing --------------------------------------------------------------------------------------
    def carriage_x(self) -> float:
        return float(self.sim.getJointState(self.arm, self.j_carriage)[0])

    def finger_contacts(self) -> tuple[bool, bool]:
        body = self.objects[self.object_class]
        left = bool(self.sim.getContactPoints(self.arm, body, self.j_left, -1))
        right = bool(self.sim.getContactPoints(self.arm, body, self.j_right, -1))
        return left, right

    def object_position(self) -> tuple[float, float, float]:
        return tuple(self.sim.getBasePositionAndOrientation(self.objects[self.object_class])[0])  # type: ignore

    def render_rgb(self, width: int = 640, height: int = 480) -> np.ndarray:
        """The scene as an RGB array (tiny renderer: headless, no GPU)."""
        sim = self.sim
        # Low, from the front: the gap between a lifted object and the table shows.
        view = sim.computeViewMatrix(cameraEyePosition=[self.travel_m + 0.16, -0.40, 0.09],
                                     cameraTargetPosition=[self.travel_m * 0.6, 0, 0.07],
                                     cameraUpVector=[0, 0, 1])
        proj = sim.computeProjectionMatrixFOV(fov=55, aspect=width / height, nearVal=0.01, farVal=5)
        _, _, rgba, _, _ = sim.getCameraImage(width, height, view, proj, renderer=p.ER_TINY_RENDERER)
        return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()

    def render_png(self, path: str | Path, width: int = 640, height: int = 480) -> Path:
        """Write a PNG of the scene."""
        out = Path(path)
        out.write_bytes(png_bytes(self.render_rgb(width, height).tobytes(), width, height))
        return out

    def close(self) -> None:
        with contextlib.suppress(p.error):
            self.sim.disconnect()

    # ----- internals ------------------------------------------------------------------------------------
    def _set_fingers(self, half_opening: float, force: float, velocity: float = 0.5) -> None:
        for j in (self.j_left, self.j_right):
            self.sim.setJointMotorControl2(self.arm, j, p.POSITION_CONTROL, targetPosition=half_opening,
                                           force=force, maxVelocity=velocity)

    def _settle(self, steps: int) -> None:
        step = self.sim.stepSimulation
        for _ in range(steps):
            step()
        self.physics_steps += steps


def png_bytes(rgb: bytes, width: int, height: int) -> bytes:
    """Encode 8-bit RGB rows as a PNG (no imaging library needed)."""
    stride = width * 3
    raw = b"".join(b"\x00" + rgb[y * stride:(y + 1) * stride] for y in range(height))

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))

    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(raw, 6)) + \
        chunk(b"IEND", b"")
