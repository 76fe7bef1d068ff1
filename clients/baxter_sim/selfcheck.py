"""What the tests check in the sim's venv: ``python -m clients.baxter_sim.selfcheck --seed N`` prints one JSON
object with the camera's facts (the object's world position projected into the frame against its segmentation
mask, the table's depth, the base frame), one grasp executed at the object's true pose (no service: it tests
the execution, not the detector), the fingers' spans, and how near each arm tracking brings the idle arm to a
target across the table."""

from __future__ import annotations

import argparse
import json
import time
from types import SimpleNamespace

import numpy as np
from scipy.spatial.transform import Rotation

from clients.baxter_sim.scene import ARM_TRACKINGS, DEFAULT_FINGER_RANGES, FINGER_RANGES, TABLE_TOP_Z, BaxterScene


def project(scene: BaxterScene, capture, point_world) -> tuple[float, float]:
    """``point_world`` in pixels (x right, y down) through the capture's intrinsics and ``camera_to_base``."""
    world_to_camera = np.linalg.inv(scene.base_to_world() @ capture.camera_to_base)
    p = world_to_camera[:3, :3] @ point_world + world_to_camera[:3, 3]
    fx, fy, cx, cy = capture.intrinsics
    return float(fx * p[0] / p[2] + cx), float(fy * p[1] / p[2] + cy)


def true_pose(scene: BaxterScene) -> SimpleNamespace:
    """The object's own pose as a base-frame grasp: its centre, its top as the robot's frame sees it, closing
    along its body y axis (a box's shorter side)."""
    centre = scene.object_position()
    w, x, y, z = scene.env.sim.data.body_xquat[scene.object_body_id]
    axes = Rotation.from_quat([x, y, z, w]).as_matrix()
    spec = scene.object_spec
    closing = axes[:, 0] if spec.kind == "box" and spec.size[0] < spec.size[1] else axes[:, 1]
    top = scene.top_near(centre[:2], radius_m=0.01) or centre[2]
    world_to_base = np.linalg.inv(scene.base_to_world())
    position = world_to_base[:3, :3] @ np.array([centre[0], centre[1], top]) + world_to_base[:3, 3]
    return SimpleNamespace(position_m=position, closing_axis=world_to_base[:3, :3] @ closing)


def pad_span_m(scene: BaxterScene, arm: str, action: float, steps: int = 60) -> float:
    """The distance (metres) between the inner faces of ``arm``'s two pads after ``steps`` control steps of gripper
    ``action`` (−1 open, 1 closed), closing on nothing: what the fingers really span."""
    scene.gripper_action[arm] = action
    scene.hold(steps)
    model, data = scene.env.sim.model, scene.env.sim.data
    pads = [model.geom_name2id(f"gripper0_{arm}_{side}_fingerpad_g0") for side in ("l", "r")]
    centres = np.linalg.norm(data.geom_xpos[pads[0]] - data.geom_xpos[pads[1]])
    return float(centres - model.geom_size[pads[0]][1] - model.geom_size[pads[1]][1])


#: The width (metres) the self-check drives the idle gripper's fingers to.
PRESHAPE_CHECK_M = 0.04
#: A target (world metres) across the table near its midline, where robosuite's OSC alone settles short of it by
#: more than the execution's reach tolerance (``studies/arm_tracking_probe.py``).
FAR_TARGET_WORLD = np.array([0.12, 0.0, 0.98])


def far_reach_errors_m(scene: BaxterScene, arm: str) -> dict[str, float]:
    """How far (metres) ``arm``'s grip site ends from :data:`FAR_TARGET_WORLD` under each tracking
    (:data:`~clients.baxter_sim.scene.ARM_TRACKINGS`), moved there as a pre-grasp is, pointing down, and back to
    its park after each; the scene's own tracking is restored."""
    from clients.baxter_sim.grasping import _move, nearest_symmetric

    own = scene.arm_tracking
    park_position, park_rotation = scene.parked[arm]
    errors = {}
    for tracking in ARM_TRACKINGS:
        scene.arm_tracking = tracking
        rotation = nearest_symmetric(np.array([1.0, 0.0]), scene.eef_pose(arm)[1])
        errors[tracking] = _move(scene, arm, FAR_TARGET_WORLD, rotation, steps=30, settle=30, correct="full")
        _move(scene, arm, park_position, park_rotation, steps=30, settle=30)
    scene.arm_tracking = own
    return errors


def check(seed: int, finger_ranges: str = DEFAULT_FINGER_RANGES) -> dict[str, object]:
    start = time.perf_counter()
    with BaxterScene(seed, finger_ranges=finger_ranges) as scene:
        built_s = time.perf_counter() - start
        capture = scene.capture()
        mask = scene.segmentation() == scene.object_body_id
        rows, cols = np.nonzero(mask)
        u, v = project(scene, capture, scene.object_position())
        table = ~mask & (scene.segmentation() == scene.env.sim.model.body_name2id("table"))
        fx, fy, cx, cy = capture.intrinsics
        r, c = np.nonzero(table)
        z = capture.depth_m[r, c]
        cloud = np.stack([(c - cx) / fx * z, (r - cy) / fy * z, z, np.ones_like(z)])
        table_z = (scene.base_to_world() @ capture.camera_to_base @ cloud)[2]
        robot_pixels = int(
            sum(
                np.count_nonzero(scene.segmentation() == b)
                for b in range(scene.env.sim.model.nbody)
                if (scene.env.sim.model.body_id2name(b) or "").startswith(("robot0_", "gripper0_"))
            )
        )
        grasp_start = time.perf_counter()
        outcome = scene.execute(true_pose(scene), 0.05)
        idle = "left" if outcome.arm == "right" else "right"
        span = {"open": pad_span_m(scene, idle, -1.0), "closed": pad_span_m(scene, idle, 1.0)}
        # The ranges switched on the same scene and back (``BaxterScene.fingers_use``, what a paired study does).
        other = next(name for name in FINGER_RANGES if name != scene.finger_ranges)
        scene.fingers_use(other)
        switched = {"ranges": other, "open": pad_span_m(scene, idle, -1.0)}
        scene.fingers_use(scene.finger_ranges)
        switched["open_back"] = pad_span_m(scene, idle, -1.0)
        # The fingers driven to a width (``BaxterScene.preshape``), as a robot opening to its grasp does.
        scene.preshape(idle, PRESHAPE_CHECK_M)
        scene.hold(60)
        preshaped = {"asked": PRESHAPE_CHECK_M, "span": pad_span_m(scene, idle, 0.0, steps=0)}
        far_reach = far_reach_errors_m(scene, idle)
        return {
            "seed": seed,
            "kind": scene.object_spec.kind,
            "rgb_shape": list(capture.rgb.shape),
            "rgb_dtype": str(capture.rgb.dtype),
            "depth_dtype": str(capture.depth_m.dtype),
            "intrinsics": list(capture.intrinsics),
            "base_in_world": scene.base_to_world()[:3, 3].tolist(),
            "mask_pixels": int(mask.sum()),
            "projection_error_px": float(np.hypot(u - cols.mean(), v - rows.mean())),
            "projected_inside_mask": bool(mask[round(v), round(u)]),
            "table_z_median_error_m": float(abs(np.median(table_z) - TABLE_TOP_Z)),
            "robot_pixels_in_view": robot_pixels,
            "outcome": outcome.to_json(),
            "pad_span_m": span,
            "pad_span_switched_m": switched,
            "pad_span_preshaped_m": preshaped,
            "far_reach_error_m": far_reach,
            "build_s": built_s,
            "grasp_s": time.perf_counter() - grasp_start,
        }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m clients.baxter_sim.selfcheck")
    parser.add_argument("--seed", type=int, default=1003)
    parser.add_argument("--finger-ranges", choices=FINGER_RANGES, default=DEFAULT_FINGER_RANGES)
    args = parser.parse_args(argv)
    print(json.dumps(check(args.seed, args.finger_ranges)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
