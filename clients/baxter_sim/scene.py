"""A simulated Baxter at a table with seeded objects, seen by a head camera: ``BaxterScene(seed)`` (one object),
``BaxterScene(seed, objects_per_scene=n)`` (a cluttered table of n, each beside another: :mod:`.objects`).

Frames (all right-handed, metres):

* **world** — robosuite's: origin on the floor under the table's centre, z up; the table top is at z = 0.8.
* **base** — the robot's base body (``robot0_base``), at (−0.66, 0, 0.924) in world with no rotation; the service's
  ``camera_to_base`` maps the camera into it, and ``pose_base`` comes back in it.
* **camera optical** — REP-103 / OpenCV: x right, y down, z forward along the view, at the head camera.

The head camera is added to the arena (Baxter's model has none): at :data:`CAMERA_POS`, looking at
:data:`CAMERA_TARGET`, so its optical axis is ~24° off vertical. Before a capture both arms are parked out of its
view, so the detector sees only the table and the objects.

On a cluttered table an object the robot lifted and held is **teleported off the table** after the judgement
(:meth:`BaxterScene.put_aside`: onto the floor beyond the camera's view, :data:`ASIDE_WORLD`), not carried: the
grasp has been judged by then, and a carried object swung through the scene would only add collisions that are no
part of the grasp. The arm then opens and goes back to its park (:meth:`BaxterScene.park`).
"""

from __future__ import annotations

import gc
import logging
import os
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from clients.baxter_sim.objects import (
    MAX_OBJECTS_PER_SCENE,
    ObjectSpec,
    draw_object,
    make_object,
    nearest_gaps_m,
    object_name,
    place_beside,
)

os.environ.setdefault("MUJOCO_GL", "egl")  # headless (Mesa EGL, no GPU); osmesa did not work here

CAMERA_NAME = "head_down"
CAMERA_POS = np.array([0.35, 0.0, 1.60])
CAMERA_TARGET = np.array([0.0, 0.0, 0.80])
CAMERA_FOVY_DEG = 45.0
IMAGE_WIDTH, IMAGE_HEIGHT = 640, 480
TABLE_TOP_Z = 0.8
#: The right arm's "ready" joint angles (s0, s1, e0, e1, w0, w1, w2; radians), hand near the table, pointing
#: down, elbow raised: the OSC controller's null-space posture. From robosuite's own initial posture (elbow low) a
#: reach towards the table's middle drives the upper arm into the torso (``right_e0`` against ``base_link``).
READY_RIGHT = np.array([0.25, -0.68, 1.12, 1.6, -0.83, 1.21, 0.75])
#: The left arm's joints mirror the right's (the signs of s0, e0, w0, w2 flip).
MIRROR = np.array([-1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
#: Parked for a capture: the ready posture with each shoulder swung 0.8 rad outwards, every link out of view.
PARK_SWING_RAD = 0.8
#: The placement range of the object's centre on the table (world x, y metres; its yaw is uniform). Nearer the
#: robot than x = −0.06 the top-down wrist runs into Baxter's body (measured: 3 of 12 reaches missed at x = −0.1).
OBJECT_X_RANGE = (-0.06, 0.10)
OBJECT_Y_RANGE = (-0.10, 0.10)
#: The drop (metres) above the table that objects are placed at, and settle from (robosuite's sampler's z_offset).
DROP_M = 0.01
#: Where a put-aside object goes (world metres): on the floor, 1.5 m to the table's left, far outside the head
#: camera's view (~29° either side of its axis) and both arms' reach; the k-th object 0.3 m further along x.
ASIDE_WORLD = np.array([-0.3, 1.5, 0.0])
#: The table's half extents (world x, y metres, robosuite's Lift: 0.8 × 0.8 m): an object whose centre is outside,
#: or lower than the table top less :data:`OFF_TABLE_DROP_M`, has left the table.
TABLE_HALF_M = 0.4
OFF_TABLE_DROP_M = 0.03


def look_at_quat_wxyz(position: NDArray[np.float64], target: NDArray[np.float64]) -> NDArray[np.float64]:
    """MuJoCo camera orientation (w, x, y, z) looking from ``position`` at ``target``, image up towards world −x.

    A MuJoCo camera looks along its −z with +y up in the image; world +z is used as the up hint.
    """
    forward = (target - position) / np.linalg.norm(target - position)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rotation = np.column_stack([right, up, -forward])
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(rotation).as_quat()
    return np.array([w, x, y, z])


def intrinsics(width: int = IMAGE_WIDTH, height: int = IMAGE_HEIGHT, fovy_deg: float = CAMERA_FOVY_DEG):
    """(fx, fy, cx, cy) pixels of MuJoCo's pinhole: square pixels, fy from the vertical field of view, and the
    principal point at the image's centre ((W − 1)/2: robosuite's own matrix uses W/2, half a pixel off)."""
    f = (height / 2.0) / np.tan(np.radians(fovy_deg) / 2.0)
    return (float(f), float(f), (width - 1) / 2.0, (height - 1) / 2.0)


class Capture(NamedTuple):
    """One head-camera frame: ``rgb`` uint8 (H, W, 3), ``depth_m`` float32 (H, W) camera z in metres,
    ``intrinsics`` (fx, fy, cx, cy) pixels, ``camera_to_base`` 4 × 4 (optical → base). A tuple, so that
    ``rgb, depth_m, intrinsics, camera_to_base = scene.capture()``."""

    rgb: NDArray[np.uint8]
    depth_m: NDArray[np.float32]
    intrinsics: tuple[float, float, float, float]
    camera_to_base: NDArray[np.float64]


def _lift_class(objects_per_scene: int = 1):
    """robosuite's ``Lift`` with its cube swapped for ``objects_per_scene`` seeded objects and a head camera added
    (built lazily: robosuite is importable only in the sim's venv)."""
    logging.getLogger("robosuite_logs").setLevel(logging.ERROR)
    from robosuite.environments.manipulation.lift import Lift
    from robosuite.models.arenas import TableArena
    from robosuite.models.tasks import ManipulationTask
    from robosuite.utils.placement_samplers import UniformRandomSampler

    class BaxterLift(Lift):
        """``Lift`` for Baxter whose objects are drawn from ``self.rng`` at every model (re)load. Keeping Lift's
        attribute name ``cube`` (the first object) keeps its observables and references working; ``clutter`` holds
        them all, the first first."""

        object_spec: ObjectSpec
        object_specs: tuple[ObjectSpec, ...]
        #: Objects to build instead of drawing them (a synthetic frame's, :mod:`clients.baxter_sim.label_trials`).
        given_specs: tuple[ObjectSpec, ...] | None = None

        def _load_model(self):
            # Lift's own _load_model would build its cube; go to ManipulationEnv's (the robots) and do the rest here.
            super(Lift, self)._load_model()
            xpos = self.robots[0].robot_model.base_xpos_offset["table"](self.table_full_size[0])
            self.robots[0].robot_model.set_base_xpos(xpos)
            arena = TableArena(
                table_full_size=self.table_full_size, table_friction=self.table_friction, table_offset=self.table_offset
            )
            arena.set_origin([0, 0, 0])
            arena.set_camera(
                CAMERA_NAME,
                pos=CAMERA_POS,
                quat=look_at_quat_wxyz(CAMERA_POS, CAMERA_TARGET),
                camera_attribs={"fovy": str(CAMERA_FOVY_DEG)},
            )
            if self.given_specs is not None:
                self.object_specs = tuple(self.given_specs)
                self.object_spec = self.object_specs[0]
            else:
                self.object_spec = draw_object(self.rng)
                drawn = (draw_object(self.rng) for _ in range(objects_per_scene - 1))
                self.object_specs = (self.object_spec, *drawn)
            self.cube = make_object(self.object_spec)
            later = enumerate(self.object_specs[1:], start=1)
            self.clutter = [self.cube, *(make_object(spec, object_name(k)) for k, spec in later)]
            self.placement_initializer = UniformRandomSampler(
                name="ObjectSampler",
                mujoco_objects=self.cube,
                x_range=OBJECT_X_RANGE,
                y_range=OBJECT_Y_RANGE,
                rotation=None,
                ensure_object_boundary_in_range=False,
                ensure_valid_placement=True,
                reference_pos=self.table_offset,
                z_offset=DROP_M,
                rng=self.rng,
            )
            self.model = ManipulationTask(
                mujoco_arena=arena,
                mujoco_robots=[r.robot_model for r in self.robots],
                mujoco_objects=self.cube if objects_per_scene == 1 else self.clutter,
            )

        def _reset_internal(self):
            super()._reset_internal()  # places the first object (Lift's sampler holds only it)
            if len(self.clutter) > 1:
                place_beside(
                    self.sim,
                    self.clutter,
                    self.rng,
                    x_range=(OBJECT_X_RANGE[0] + self.table_offset[0], OBJECT_X_RANGE[1] + self.table_offset[0]),
                    y_range=(OBJECT_Y_RANGE[0] + self.table_offset[1], OBJECT_Y_RANGE[1] + self.table_offset[1]),
                    bottom_z=self.table_offset[2] + DROP_M,
                )

    return BaxterLift


def top_down_rotation(closing_xy: NDArray[np.float64]) -> NDArray[np.float64]:
    """The end effector's world rotation (columns x, y, z) for a top-down grasp closing along ``closing_xy``:
    Baxter's gripper frame has approach = +z and closing = −x (``rethink_gripper.xml``)."""
    closing = np.array([closing_xy[0], closing_xy[1], 0.0])
    closing /= np.linalg.norm(closing)
    z = np.array([0.0, 0.0, -1.0])
    x = -closing
    return np.column_stack([x, np.cross(z, x), z])


def nearest_symmetric(closing_xy: NDArray[np.float64], current: NDArray[np.float64]) -> NDArray[np.float64]:
    """Of the two top-down rotations closing along ±``closing_xy`` (a parallel gripper is symmetric under a half
    turn about its approach), the one nearer ``current``: the other asks the wrist for up to 180° and stalls."""
    options = [top_down_rotation(closing_xy), top_down_rotation(-np.asarray(closing_xy))]
    angles = [np.arccos(np.clip((np.trace(r.T @ current) - 1.0) / 2.0, -1.0, 1.0)) for r in options]
    return options[int(np.argmin(angles))]


#: How the fingers' actuators are ranged: ``joints`` (each its own joint's range: the span of Baxter's electric
#: gripper, which the ``rethink_electric`` preset and the objects' sizes (:mod:`.objects`) take), or ``robosuite`` as
#: its ``rethink_gripper.xml`` has them (each finger the other's control range, so the pads open only where the two
#: overlap: the simulator of every run reported before ``reports/studies/baxter_span_paired/``, and of the default
#: model's tries). The spans each gives are the robot client's ``SIM_GRIPPER_JOINT_RANGES`` and ``SIM_GRIPPER``,
#: which the self-check measures.
FINGER_RANGES = ("robosuite", "joints")
#: The scene's ranges unless told: Baxter's own span (adopted in ``reports/studies/baxter_span_paired/``).
DEFAULT_FINGER_RANGES = "joints"
#: The pads' span (metres between their inner faces; closed, open) under each ranging, as the self-check measures
#: it (``clients/baxter_sim/selfcheck.py``; a test holds the robot client's gripper JSON to it).
PAD_SPAN_M = {"robosuite": (0.0134, 0.0596), "joints": (0.0144, 0.0786)}
#: How an arm follows its target: ``osc``, robosuite's operational-space controller alone (it has no integral
#: action: its null-space posture and the arm's load leave a steady error that grows across the table, so a grasp
#: there lands off its target or stalls short of its pre-grasp, the simulator of every run reported before
#: ``reports/studies/arm_tracking/``), or ``corrected``, with an outer loop that moves the command by the grip site's
#: remaining error while a move settles (:func:`clients.baxter_sim.grasping._move`), as a position-controlled arm
#: reaches its target.
ARM_TRACKINGS = ("osc", "corrected")
#: The scene's tracking unless told.
DEFAULT_ARM_TRACKING = "osc"


class BaxterScene:
    """Baxter (both arms, Rethink electric grippers) at robosuite's table, with ``objects_per_scene`` objects
    drawn from ``seed`` (one by default).

    ``reset(seed)`` draws the next episode's objects and poses (the model is rebuilt: the kinds may change);
    ``capture()`` renders the head camera; ``execute(pose_base, opening_m)`` runs a grasp
    (:mod:`clients.baxter_sim.grasping`); on a cluttered table ``put_aside(indices)`` and ``park()`` clear up after
    it and ``on_table()`` says which objects are left. Actions are 14 numbers: the right arm's absolute world pose
    0:6 (position, rotation vector), the left arm's 6:12, then the right and left grippers (−1 open, +1 closed).
    """

    def __init__(
        self,
        seed: int,
        *,
        objects_per_scene: int = 1,
        width: int = IMAGE_WIDTH,
        height: int = IMAGE_HEIGHT,
        finger_ranges: str = DEFAULT_FINGER_RANGES,
        arm_tracking: str = DEFAULT_ARM_TRACKING,
    ) -> None:
        from robosuite.controllers import load_composite_controller_config

        if not 1 <= objects_per_scene <= MAX_OBJECTS_PER_SCENE:
            raise ValueError(f"objects_per_scene must be in 1..{MAX_OBJECTS_PER_SCENE}, got {objects_per_scene}")
        if finger_ranges not in FINGER_RANGES:
            raise ValueError(f"finger_ranges must be one of {FINGER_RANGES}, got {finger_ranges!r}")
        self.finger_ranges = finger_ranges
        if arm_tracking not in ARM_TRACKINGS:
            raise ValueError(f"arm_tracking must be one of {ARM_TRACKINGS}, got {arm_tracking!r}")
        #: How the arms follow their targets (:data:`ARM_TRACKINGS`); a study may switch it between grasps.
        self.arm_tracking = arm_tracking

        config = load_composite_controller_config(robot="Baxter")
        for arm in ("right", "left"):
            # Absolute world-frame targets: the grasp pose is a place, not a velocity. kp 300 tracks within ~7 mm.
            config["body_parts"][arm].update(input_type="absolute", input_ref_frame="world", kp=300)
        self.width, self.height = width, height
        self.objects_per_scene = objects_per_scene
        self.env = _lift_class(objects_per_scene)(
            robots="Baxter",
            controller_configs=config,
            has_renderer=False,
            has_offscreen_renderer=True,
            use_camera_obs=False,
            use_object_obs=False,
            ignore_done=True,
            hard_reset=True,
            seed=seed,
        )
        self.seed = seed
        self.reset(seed)

    # --- the episode ---------------------------------------------------------------------------------------

    def reset(
        self,
        seed: int,
        *,
        specs: tuple[ObjectSpec, ...] | None = None,
        poses_world: list[tuple[NDArray[np.float64], NDArray[np.float64]]] | None = None,
    ) -> ObjectSpec:
        """A new episode: the objects drawn from ``seed``, both arms parked out of view, the objects settled;
        returns the first object's spec (all: :attr:`object_specs`). ``specs`` (as many as the scene's objects)
        are built instead of drawn, and ``poses_world`` (a position, metres, and a quaternion w x y z each) put them
        where they are to rest before they settle."""
        if specs is not None and len(specs) != self.objects_per_scene:
            raise ValueError(f"this scene holds {self.objects_per_scene} objects, got {len(specs)} specs")
        self.seed = seed
        self.env.rng = np.random.default_rng(seed)
        self.env.given_specs = specs
        self._free_render_context()
        self.env.reset()
        if poses_world is not None:
            for obj, (position, quat_wxyz) in zip(self.env.clutter, poses_world, strict=True):
                self.env.sim.data.set_joint_qpos(obj.joints[0], np.concatenate([position, quat_wxyz]))
                self.env.sim.data.set_joint_qvel(obj.joints[0], np.zeros(6))
            self.env.sim.forward()
        # A hard reset drops the old MjSim, its model and data, but they sit in reference cycles (robosuite's
        # observables and sensors point back at the env), so only the cycle collector frees them, at its own pace,
        # and the process grew episode by episode (the summary's rss_mb). Collected here, every episode.
        gc.collect()
        robot = self.env.robots[0]
        self._xml_finger_ranges = {
            arm: self.env.sim.model.actuator_ctrlrange[robot._ref_joint_gripper_actuator_indexes[arm]].copy()
            for arm in ("right", "left")
        }
        self.fingers_use(self.finger_ranges)
        self.gripper_models = robot.gripper
        self.object = self.env.cube
        self.object_body_id = self.env.cube_body_id
        self.objects = list(self.env.clutter)
        self.object_body_ids = [self.env.sim.model.body_name2id(o.root_body) for o in self.objects]
        self.put_aside_indices: list[int] = []
        park_right = READY_RIGHT + np.array([-PARK_SWING_RAD, 0, 0, 0, 0, 0, 0])
        sim = self.env.sim
        # The robot starts parked (robosuite itself starts each episode by setting the joints to a posture).
        sim.data.qpos[robot._ref_joint_pos_indexes] = np.concatenate([park_right, park_right * MIRROR])
        sim.data.qvel[robot._ref_joint_vel_indexes] = 0.0
        sim.forward()
        for arm, ready in (("right", READY_RIGHT), ("left", READY_RIGHT * MIRROR)):
            robot.composite_controller.part_controllers[arm].update_initial_joints(ready)
        self.targets = {arm: self.eef_pose(arm) for arm in ("right", "left")}
        self.parked = dict(self.targets)
        #: Each arm's command offset from its target (metres, world), kept by a ``corrected`` tracking.
        self.tracking_offsets = {arm: np.zeros(3) for arm in ("right", "left")}
        self.gripper_action = {"right": -1.0, "left": -1.0}
        self.hold(10)  # the object settles on the table
        self.last_capture: Capture | None = None
        return self.env.object_spec

    def fingers_use(self, finger_ranges: str) -> None:
        """Each finger's position actuator given the control range ``finger_ranges`` names, until the next reset
        (which sets the scene's own, ``self.finger_ranges``): ``"joints"`` its own joint's range, ``"robosuite"``
        the range ``rethink_gripper.xml`` gives it, the other finger's, so that the pads open only to where the two
        ranges overlap. The model is rebuilt at every reset, and robosuite's gripper controller keeps its own copy
        of the ranges, so both are set. A study may switch between them on one table
        (``studies/paired_states.py --b-finger-ranges``); the fingers move to the new range at the next step."""
        if finger_ranges not in FINGER_RANGES:
            raise ValueError(f"finger_ranges must be one of {FINGER_RANGES}, got {finger_ranges!r}")
        self.finger_ranges_now = finger_ranges
        model = self.env.sim.model
        robot = self.env.robots[0]
        for arm in ("right", "left"):
            actuators = robot._ref_joint_gripper_actuator_indexes[arm]
            for k, actuator in enumerate(actuators):
                joint_range = model.jnt_range[model.actuator_trnid[actuator, 0]]
                model.actuator_ctrlrange[actuator] = (
                    joint_range if finger_ranges == "joints" else self._xml_finger_ranges[arm][k]
                )
            controller = robot.part_controllers[robot.get_gripper_name(arm)]
            controller.actuator_min = model.actuator_ctrlrange[actuators, 0].copy()
            controller.actuator_max = model.actuator_ctrlrange[actuators, 1].copy()

    @property
    def object_spec(self) -> ObjectSpec:
        return self.env.object_spec

    @property
    def object_specs(self) -> tuple[ObjectSpec, ...]:
        """Every object's spec, in the order of :attr:`objects` (the first is :attr:`object_spec`)."""
        return self.env.object_specs

    def put_aside(self, indices: list[int]) -> None:
        """Teleport the objects ``indices`` (of :attr:`objects`) off the table, at rest on the floor beside it
        (:data:`ASIDE_WORLD`); for a lifted object, once its grasp has been judged."""
        sim = self.env.sim
        for index in indices:
            obj = self.objects[index]
            where = ASIDE_WORLD + np.array([0.3 * index, 0.0, 0.005 - obj.bottom_offset[-1]])
            sim.data.set_joint_qpos(obj.joints[0], np.concatenate([where, [1.0, 0.0, 0.0, 0.0]]))
            sim.data.set_joint_qvel(obj.joints[0], np.zeros(6))
            self.put_aside_indices.append(int(index))
        sim.forward()

    def park(self) -> None:
        """Both grippers open and both arms back at their parked pose, out of the camera's view
        (:func:`clients.baxter_sim.grasping.retreat`)."""
        from clients.baxter_sim.grasping import retreat

        retreat(self)

    def on_table(self) -> list[int]:
        """The indices of the objects still on the table: not put aside, centre over the table, not dropped below
        its top by more than :data:`OFF_TABLE_DROP_M`."""
        positions = self.object_positions()
        return [
            k
            for k, (x, y, z) in enumerate(positions)
            if k not in self.put_aside_indices
            and max(abs(x), abs(y)) < TABLE_HALF_M
            and z > TABLE_TOP_Z - OFF_TABLE_DROP_M
        ]

    def neighbour_gaps_m(self) -> list[float]:
        """Each object's distance (metres, between collision geoms; ≤ 0 touching) to its nearest other object;
        ``[]`` with one object."""
        return nearest_gaps_m(self.env.sim, self.objects)

    def step(self) -> None:
        """One control step (50 ms at 20 Hz) towards ``self.targets`` with ``self.gripper_action``."""
        from scipy.spatial.transform import Rotation

        parts = []
        for arm in ("right", "left"):
            position, rotation = self.targets[arm]
            parts.append(np.concatenate([position, Rotation.from_matrix(rotation).as_rotvec()]))
        parts.append([self.gripper_action["right"], self.gripper_action["left"]])
        self.env.step(np.concatenate(parts))

    def hold(self, steps: int) -> None:
        for _ in range(steps):
            self.step()

    # --- state read from the simulator ------------------------------------------------------------------------

    def eef_pose(self, arm: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The ``arm``'s grip site in world: position (3,) metres, rotation (3, 3)."""
        site = self.env.robots[0].eef_site_id[arm]
        data = self.env.sim.data
        return np.array(data.site_xpos[site]), np.array(data.site_xmat[site]).reshape(3, 3)

    def object_position(self) -> NDArray[np.float64]:
        """The (first) object's body origin in world, metres."""
        return np.array(self.env.sim.data.body_xpos[self.object_body_id])

    def object_positions(self) -> NDArray[np.float64]:
        """Every object's body origin in world, metres, (N, 3) in the order of :attr:`objects`."""
        return np.array(self.env.sim.data.body_xpos[self.object_body_ids])

    def object_up_axes(self) -> NDArray[np.float64]:
        """Every object's body z axis in world (unit vectors, (N, 3)): upright objects start with (0, 0, 1)."""
        return np.array(self.env.sim.data.body_xmat[self.object_body_ids]).reshape(-1, 3, 3)[:, :, 2]

    def base_to_world(self) -> NDArray[np.float64]:
        """4 × 4 pose of the robot's base body in world (measured: translation (−0.66, 0, 0.924), no rotation)."""
        data = self.env.sim.data
        root = self.env.robots[0].robot_model.root_body
        transform = np.eye(4)
        transform[:3, :3] = np.array(data.get_body_xmat(root)).reshape(3, 3)
        transform[:3, 3] = data.get_body_xpos(root)
        return transform

    # --- the camera -----------------------------------------------------------------------------------------

    def capture(self) -> Capture:
        """The head camera's frame (arms parked before it, by :meth:`reset`)."""
        from robosuite.utils import camera_utils

        sim = self.env.sim
        rgb, depth = self._render(CAMERA_NAME, depth=True)
        if not np.isfinite(depth).all():
            raise RuntimeError("the head camera's depth buffer holds NaN: the offscreen context is not usable")
        rgb = np.ascontiguousarray(rgb[::-1])  # MuJoCo's rows come bottom-up
        depth = np.clip(np.asarray(depth[::-1], dtype=np.float64), 0.0, 1.0)  # float32 buffer: may round past 1
        depth_m = np.ascontiguousarray(camera_utils.get_real_depth_map(sim, depth), dtype=np.float32)
        camera_to_world = camera_utils.get_camera_extrinsic_matrix(sim, CAMERA_NAME)  # already optical (x r, y d)
        camera_to_base = np.linalg.inv(self.base_to_world()) @ camera_to_world
        self.last_capture = Capture(rgb, depth_m, intrinsics(self.width, self.height), camera_to_base)
        return self.last_capture

    def _free_render_context(self) -> None:
        """Free the sim's offscreen context before a hard reset replaces it, with it current. Left to robosuite,
        the old context's ``__del__`` runs after the new one exists: its ``mjr_freeContext`` deletes GL objects of
        whatever context is current (the new one's) and its EGL ``free`` calls ``eglReleaseThread``, so every
        later frame is uninitialised memory (measured: noise in the colour, NaN in the depth). Freed here, the
        later ``__del__`` finds nothing left to free."""
        context = self.env.sim._render_context_offscreen
        if context is not None:
            context.gl_ctx.make_current()
            context.con.free()
            context.gl_ctx.free()

    def _render(self, camera: str, *, depth: bool = False, segmentation: bool = False):
        sim = self.env.sim
        return sim.render(
            width=self.width, height=self.height, camera_name=camera, depth=depth, segmentation=segmentation
        )

    def top_near(self, xy_world: NDArray[np.float64], radius_m: float) -> float | None:
        """The highest surface (world z, metres; the 95th percentile, against stray pixels) the last capture saw
        within ``radius_m`` of ``xy_world`` on the table; ``None`` without a capture or points there."""
        if self.last_capture is None:
            return None
        _, depth_m, (fx, fy, cx, cy), camera_to_base = self.last_capture
        rows, cols = np.nonzero(np.isfinite(depth_m) & (depth_m > 0))
        z = depth_m[rows, cols].astype(np.float64)
        points = np.stack([(cols - cx) / fx * z, (rows - cy) / fy * z, z])
        transform = self.base_to_world() @ camera_to_base
        world = transform[:3, :3] @ points + transform[:3, 3:4]
        near = np.hypot(world[0] - xy_world[0], world[1] - xy_world[1]) < radius_m
        return float(np.percentile(world[2, near], 95)) if near.any() else None

    def render(self, camera: str = "frontview") -> NDArray[np.uint8]:
        """An RGB view from one of robosuite's cameras (the report's frame after the lift)."""
        rgb = self._render(camera)
        return np.ascontiguousarray(rgb[::-1])

    def segmentation(self) -> NDArray[np.int32]:
        """Per pixel of the head camera, the MuJoCo body id its geom belongs to (−1 for background)."""
        sim = self.env.sim
        seg = self._render(CAMERA_NAME, segmentation=True)
        geom_ids = seg[::-1, :, 1].astype(np.int64)
        bodies = np.full(geom_ids.shape, -1, dtype=np.int32)
        valid = geom_ids >= 0
        bodies[valid] = np.asarray(sim.model.geom_bodyid)[geom_ids[valid]]
        return bodies

    def preshape(self, arm: str, opening_m: float) -> None:
        """``arm``'s fingers driven to stand ``opening_m`` apart (clipped to the span :data:`PAD_SPAN_M` gives the
        fingers' ranges), and held there until the gripper is next commanded open or closed. robosuite's Rethink
        gripper integrates the sign of its action (−1 opens, +1 closes, 0 holds), so it cannot be commanded to a
        width: its target (``current_action``, linear in the fingers' positions between the closed and open ends
        of their ranges) is set here directly, as Baxter's electric gripper takes a position command."""
        closed, wide = PAD_SPAN_M[self.finger_ranges_now]
        level = float(np.clip(1.0 - 2.0 * (opening_m - closed) / (wide - closed), -1.0, 1.0))
        self.gripper_models[arm].current_action = np.array([level, -level])
        self.gripper_action[arm] = 0.0

    def execute(self, pose_base, opening_m: float, preshape_m: float | None = None):
        """Run the grasp at ``pose_base`` (the service's pose in the base frame) and judge it from the simulator,
        the fingers opened to ``preshape_m`` before the descent (fully when ``None``); see
        :func:`clients.baxter_sim.grasping.execute`."""
        from clients.baxter_sim.grasping import execute

        return execute(self, pose_base, opening_m, preshape_m)

    def close(self) -> None:
        self.env.close()

    def __enter__(self) -> BaxterScene:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()
