"""SimRobot: a velocity-controlled mobile base with a forward RGB-D camera, in MuJoCo (SIMULATION).

Why: it satisfies ``robot_api.robot.Robot`` structurally (``now``, ``observe``, ``command``,
``pose``) so a mission tree runs against it exactly as against a real base, and it adds the
ground truth a scenario test needs (object positions, the robot's true velocity, counts of
rendered frames).

How it behaves like the real thing:
    * ``command`` takes ``vx``/``wz`` like a quadruped's ``/cmd_vel``; commands are clamped
      to the base's limits and tracked by velocity actuators (a short lag, bounded force), so
      the base is stopped by walls and obstacles rather than passing through them.
    * Physics steps at a fixed ``physics_dt``; ``step(dt)`` advances whole physics steps.
    * Frames are rendered headless (EGL), shadows and anti-aliasing off, and only when asked
      for: ``observe()`` returns an observation whose RGB and depth render on first access.
    * Depth carries seeded noise that grows with range, like a stereo camera.
    * ``depth=False`` withholds depth from every observation (``Observation.depth`` is None),
      as on a monocular robot such as the lab's Pupper, so the monocular path (ground-plane
      ranges, no obstacle clearance, a capped speed) can be tested. The simulator's own
      sensors, the ground-truth detector and the simulated VLM, still read its segmentation
      and truth: they stand in for a detector and a VLM, not for a depth camera.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Optional

import mujoco
import numpy as np

from perception.obstacles import MONOCULAR_MAX_VX
from perception.types import CameraIntrinsics, Observation, Pose2D, Pose3D, Twist
from sim.scenarios import Scenario
from sim.scene import Lighting, RobotBody, build_mjcf

#: MuJoCo cameras look down -z with +y up; the optical frame is x right, y down, z forward.
_MUJOCO_TO_OPTICAL = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class BaseLimits:
    """The base's own limits; commands beyond them are clamped.

    Args:
        max_vx: |forward speed|, m/s.
        max_wz: |yaw rate|, rad/s.
    """

    max_vx: float = 1.0
    max_wz: float = 2.0


#: GL contexts of closed cameras, by size, kept for the next camera of this process: a MuJoCo
#: render context made in a GL context already used costs about a quarter of one made in a
#: fresh one (a suite's worker builds one world per episode). Frames are the same bit for bit
#: (``tests/test_worker_reuse.py``): the render context, which holds the model's textures and
#: buffers, is still made new for every camera; only the EGL surface is kept.
_SPARE_GL: dict[tuple[int, int], list] = {}
#: Spare contexts kept per size: more cameras than this alive at once is a test, not a suite.
MAX_SPARE_GL = 2


def _take_gl(width: int, height: int) -> "mujoco.GLContext":
    spare = _SPARE_GL.get((width, height))
    return spare.pop() if spare else mujoco.GLContext(width, height)


def _give_back_gl(gl: "mujoco.GLContext", width: int, height: int) -> None:
    spare = _SPARE_GL.setdefault((width, height), [])
    if len(spare) < MAX_SPARE_GL:
        spare.append(gl)
    else:
        gl.free()


def free_spare_gl() -> None:
    """Frees the kept GL contexts (a worker about to exit, or a test that counts contexts)."""
    for spare in _SPARE_GL.values():
        while spare:
            spare.pop().free()


class OffscreenCamera:
    """Renders RGB+depth (one pass) and segmentation (a second pass) of one MJCF camera."""

    def __init__(self, model: mujoco.MjModel, camera: str, width: int, height: int) -> None:
        self.model = model
        self.width, self.height = width, height
        self.camera_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if self.camera_id < 0:
            raise ValueError(f"no camera named {camera!r} in the model")
        self._gl = _take_gl(width, height)
        self._gl.make_current()
        self._scene = mujoco.MjvScene(model, maxgeom=2000)
        self._option = mujoco.MjvOption()
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._cam.fixedcamid = self.camera_id
        self._context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._context)
        self._context.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self._rect = mujoco.MjrRect(0, 0, width, height)
        extent = model.stat.extent
        self._near = float(model.vis.map.znear * extent)
        self._far = float(model.vis.map.zfar * extent)
        self.frames = 0

    def _update(self, data: mujoco.MjData, segmentation: bool) -> None:
        self._gl.make_current()
        mujoco.mjv_updateScene(self.model, data, self._option, None, self._cam,
                               mujoco.mjtCatBit.mjCAT_ALL.value, self._scene)
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = segmentation
        self._scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = segmentation

    def _depth_from_buffer(self, raw: np.ndarray) -> np.ndarray:
        # Reversed-Z (ZEROFAR) depth buffer to metric z-depth.
        near, far = np.float32(self._near), np.float32(self._far)
        c = np.float32(-0.5) * (-(far + near) / (far - near)) - np.float32(0.5)
        d = np.float32(-0.5) * (-(np.float32(2) * far * near) / (far - near))
        return np.flipud((d / (raw.astype(np.float64) + c)).astype(np.float32)).copy()

    def render_rgbd(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """One render pass; returns ``(rgb uint8 (H, W, 3), z-depth float32 (H, W) metres)``."""
        self._update(data, segmentation=False)
        mujoco.mjr_render(self._rect, self._scene, self._context)
        rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)
        raw = np.empty((self.height, self.width), dtype=np.float32)
        mujoco.mjr_readPixels(rgb, raw, self._rect, self._context)
        self.frames += 1
        return np.flipud(rgb).copy(), self._depth_from_buffer(raw)

    def render_segmentation_depth(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """One segmentation pass; returns ``(geom id per pixel int32 (H, W), -1 background; z-depth)``.

        The depth buffer of a segmentation pass is the same geometry as a colour pass, so a
        consumer that needs only labels and depth (the ground-truth detector) costs one pass.
        """
        self._update(data, segmentation=True)
        mujoco.mjr_render(self._rect, self._scene, self._context)
        rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)
        raw = np.empty((self.height, self.width), dtype=np.float32)
        mujoco.mjr_readPixels(rgb, raw, self._rect, self._context)
        self.frames += 1
        seg = rgb[..., 0].astype(np.int32) + (rgb[..., 1].astype(np.int32) << 8) + (rgb[..., 2].astype(np.int32) << 16)
        lut = np.full(self._scene.ngeom + 1, -1, dtype=np.int32)
        for i in range(self._scene.ngeom):
            geom = self._scene.geoms[i]
            if geom.segid != -1 and geom.objtype == mujoco.mjtObj.mjOBJ_GEOM:
                lut[geom.segid + 1] = geom.objid
        seg = np.clip(seg, 0, self._scene.ngeom)
        return np.flipud(lut[seg]).copy(), self._depth_from_buffer(raw)

    def close(self) -> None:
        if self._gl is not None:
            self._context.free()
            _give_back_gl(self._gl, self.width, self.height)
            self._gl = None


class SimRobot:
    """A simulated base in a scenario's world (SIMULATION).

    Args:
        scenario: the world.
        seed: seeds the depth noise (and nothing else here; the world itself is deterministic).
        width: camera image width.
        height: camera image height.
        physics_dt: physics step, seconds.
        limits: the base's velocity limits.
        depth_noise: standard deviation of depth noise at 1 m, metres (grows with range squared).
        body: robot geometry and camera mount.
        lighting: the scene's lighting.
        depth: False withholds depth from the observations (a monocular robot).
        monocular_max_vx: the forward speed (m/s) the driving leaves keep to on frames without
            depth (``perception.obstacles.monocular_max_vx`` reads it).
    """

    def __init__(self, scenario: Scenario, seed: int = 0, width: int = 320, height: int = 240,
                 physics_dt: float = 0.005, limits: BaseLimits = BaseLimits(), depth_noise: float = 0.003,
                 body: RobotBody = RobotBody(), lighting: Lighting = Lighting(),
                 mjcf: Optional[str] = None, clock_start_s: float = 0.0, depth: bool = True,
                 monocular_max_vx: float = MONOCULAR_MAX_VX) -> None:
        if not math.isfinite(clock_start_s):
            raise ValueError(f"clock_start_s must be finite, got {clock_start_s!r}")
        if not isinstance(depth, bool):
            raise ValueError(f"depth must be True or False, got {depth!r}")
        if isinstance(monocular_max_vx, bool) or not isinstance(monocular_max_vx, (int, float)) or \
                not (math.isfinite(monocular_max_vx) and monocular_max_vx > 0.0):
            raise ValueError(f"monocular_max_vx must be a positive finite speed in m/s, got {monocular_max_vx!r}")
        self.depth = depth
        self.monocular_max_vx = float(monocular_max_vx)
        self.clock_start_s = float(clock_start_s)
        if width < 16 or height < 16 or width > 640 or height > 480:
            raise ValueError(f"camera size {width}x{height} must be within 16x16 .. 640x480")
        if not (math.isfinite(physics_dt) and 0.0 < physics_dt <= 0.05):
            raise ValueError(f"physics_dt must be in (0, 0.05], got {physics_dt!r}")
        self.scenario = scenario
        self.limits = limits
        self.body = body
        self.depth_noise = depth_noise
        self._rng = np.random.default_rng(seed)
        self.model = mujoco.MjModel.from_xml_string(mjcf or build_mjcf(scenario, body=body, lighting=lighting))
        self.model.opt.timestep = physics_dt
        self.data = mujoco.MjData(self.model)
        self.intrinsics = CameraIntrinsics.from_vertical_fov(width, height, body.fovy_deg)
        self.camera = OffscreenCamera(self.model, "front", width, height)
        self._joint_qpos = [self.model.jnt_qposadr[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, n)]
                            for n in ("robot_x", "robot_y", "robot_yaw")]
        self._joint_dof = [self.model.jnt_dofadr[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, n)]
                           for n in ("robot_x", "robot_y", "robot_yaw")]
        x0, y0, yaw0 = scenario.robot
        for adr, value in zip(self._joint_qpos, (x0, y0, math.radians(yaw0))):
            self.data.qpos[adr] = value
        mujoco.mj_forward(self.model, self.data)
        self._command = Twist.zero()
        self._observation: Optional[Observation] = None
        self._observation_step = -1
        self._frame: dict[str, np.ndarray] = {}
        self.steps = 0
        self.observations = 0
        #: Camera passes answered from the last pass of the same kind, the scene unmoved (see _pass).
        self.passes_reused = 0
        self._last_pass: dict[str, tuple] = {}
        #: A ``perception.latency.LatencyMonitor`` that gets each camera pass's wall ms as ``render``.
        self.monitor = None
        self.geom_names = [mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_GEOM, i) or ""
                           for i in range(self.model.ngeom)]

    # ------------------------------------------------------------------ the Robot protocol

    def now(self) -> float:
        """Simulated seconds (the one clock): ``clock_start_s`` plus the time stepped so far.

        A later episode can start its clock where an earlier one's memory ended, as a real
        robot's clock would have moved on between two missions.
        """
        return self.clock_start_s + self.steps * self.model.opt.timestep

    def pose(self) -> Pose2D:
        """Odometry pose (perfect in simulation) in the world frame."""
        x, y, yaw = (float(self.data.qpos[i]) for i in self._joint_qpos)
        return Pose2D(x, y, math.atan2(math.sin(yaw), math.cos(yaw)))

    def command(self, twist: Twist) -> None:
        """Sets the velocity command, clamped to the base's limits (non-finite -> 0)."""
        vx = twist.vx if math.isfinite(twist.vx) else 0.0
        wz = twist.wz if math.isfinite(twist.wz) else 0.0
        self._command = Twist(min(max(vx, -self.limits.max_vx), self.limits.max_vx),
                              min(max(wz, -self.limits.max_wz), self.limits.max_wz))

    def observe(self) -> Observation:
        """The camera's view of the current state; RGB and depth render lazily, once per state
        (no depth at all with ``depth=False``)."""
        if self._observation is not None and self._observation_step == self.steps:
            return self._observation
        cam_pos = self.data.cam_xpos[self.camera.camera_id].copy()
        cam_mat = self.data.cam_xmat[self.camera.camera_id].reshape(3, 3)
        optical = cam_mat @ _MUJOCO_TO_OPTICAL
        step = self.steps
        self._frame = {}

        def channel(name: str) -> Callable[[], np.ndarray]:
            def get() -> np.ndarray:
                return self._channel(step, name)
            return get

        self._observation = Observation(self.now(), Pose3D(cam_pos, optical), self.intrinsics, channel("rgb"),
                                        channel("depth") if self.depth else None)
        self._observation_step = self.steps
        self.observations += 1
        return self._observation

    # ------------------------------------------------------------------ simulation

    def step(self, dt: float) -> None:
        """Advances physics by ``dt`` seconds (whole physics steps) under the last command."""
        n = max(1, int(round(dt / self.model.opt.timestep)))
        ix, iy, iyaw = self._joint_dof
        for _ in range(n):
            yaw = self.pose().yaw
            self.data.ctrl[0] = self._command.vx * math.cos(yaw)
            self.data.ctrl[1] = self._command.vx * math.sin(yaw)
            self.data.ctrl[2] = self._command.wz
            mujoco.mj_step(self.model, self.data)
            self.steps += 1

    def _channel(self, step: int, name: str) -> np.ndarray:
        """A channel (``rgb``, ``depth``, ``segmentation``) of the frame at ``step``, rendered once."""
        if step != self.steps:
            raise RuntimeError("this observation is from an earlier simulation step; observe() again")
        if name not in self._frame:
            start = time.perf_counter()
            if name == "segmentation":
                seg, depth = self._pass("segmentation", self.camera.render_segmentation_depth)
                self._frame["segmentation"] = seg
            else:
                rgb, depth = self._pass("rgb", self.camera.render_rgbd)
                self._frame["rgb"] = rgb
            if self.depth and "depth" not in self._frame:
                if self.depth_noise > 0.0:
                    # depth + noise * sigma * depth * depth, in that order, in one buffer: the
                    # same float32 values as with a temporary per product, at a third of the cost.
                    noise = self._rng.standard_normal(depth.shape).astype(np.float32)
                    noise *= np.float32(self.depth_noise)
                    noise *= depth
                    noise *= depth
                    noise += depth
                    depth = noise
                self._frame["depth"] = depth
            if self.monitor is not None:
                self.monitor.record("render", (time.perf_counter() - start) * 1e3)
        return self._frame[name]

    def _scene_state(self) -> np.ndarray:
        """Everything a camera pass depends on that moves: every geom's and light's pose and the camera's."""
        data = self.data
        return np.concatenate((data.geom_xpos.ravel(), data.geom_xmat.ravel(), data.light_xpos.ravel(),
                               data.light_xdir.ravel(), data.cam_xpos.ravel(), data.cam_xmat.ravel()))

    def _pass(self, kind: str, render: Callable) -> tuple[np.ndarray, np.ndarray]:
        """A camera pass of ``kind``, or copies of the last one when the scene has not moved since.

        A parked robot in a still world renders the same pixels tick after tick (10-40 % of a
        hybrid pattern's frames, waiting on the VLM); the renderer is deterministic, so the same
        poses give the same image and depth buffer bit for bit. The depth noise is still drawn
        for every frame by the caller, so the random stream, and the trace, are unchanged.
        """
        state = self._scene_state()
        last = self._last_pass.get(kind)
        if last is not None and np.array_equal(last[0], state):
            self.passes_reused += 1
            return last[1].copy(), last[2].copy()
        image, depth = render(self.data)
        self._last_pass[kind] = (state, image.copy(), depth.copy())
        return image, depth

    def rendered_channels(self) -> dict[str, np.ndarray]:
        """The channels (``rgb``, ``depth``, ``segmentation``) already rendered for the current
        step, without rendering anything: for observers such as a recorder, which must not add
        renders (or random draws) to the run they watch. Empty when nothing was rendered."""
        if self._observation_step != self.steps:
            return {}
        return dict(self._frame)

    def segmentation(self, observation: Observation) -> np.ndarray:
        """Ground-truth segmentation (geom id per pixel, -1 background) of ``observation``'s frame.

        Raises:
            RuntimeError: if the simulation has stepped since the observation was made.
        """
        if observation is not self._observation:
            raise RuntimeError("segmentation is only available for the robot's latest observation")
        return self._channel(self._observation_step, "segmentation")

    # ------------------------------------------------------------------ ground truth for tests

    @property
    def last_command(self) -> Twist:
        return self._command

    def velocity(self) -> Twist:
        """The base's true velocity (forward speed, yaw rate)."""
        vx_w, vy_w, wz = (float(self.data.qvel[i]) for i in self._joint_dof)
        yaw = self.pose().yaw
        return Twist(vx_w * math.cos(yaw) + vy_w * math.sin(yaw), wz)

    def camera_on_base(self) -> Pose3D:
        """The camera's optical frame in the base frame (the mount a robot's ``/tf_static`` gives),
        read from MuJoCo's state: nothing is rendered and no observation is counted."""
        cam = self.camera.camera_id
        optical = np.asarray(self.data.cam_xmat[cam], dtype=float).reshape(3, 3) @ _MUJOCO_TO_OPTICAL
        pose = self.pose()
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        base = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        offset = np.asarray(self.data.cam_xpos[cam], dtype=float) - np.array([pose.x, pose.y, 0.0])
        return Pose3D(base.T @ offset, base.T @ optical)

    def teleport(self, x: float, y: float, yaw: float) -> None:
        """Puts the base at a pose, at rest (for tests and dataset rendering; the clock keeps running)."""
        for adr, value in zip(self._joint_qpos, (x, y, yaw)):
            self.data.qpos[adr] = value
        for adr in self._joint_dof:
            self.data.qvel[adr] = 0.0
        mujoco.mj_forward(self.model, self.data)
        self._observation = None

    def object_position(self, name: str) -> np.ndarray:
        """World position of an object's body centre."""
        body = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, f"obj:{name}")
        if body < 0:
            raise KeyError(name)
        return self.data.xpos[body].copy()

    def close(self) -> None:
        """Frees the GL context."""
        self.camera.close()

    def __enter__(self) -> "SimRobot":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
