"""``POST /grasp``: one RGB-D frame in (multipart), the best grasp rectangle and its 7-D pose out."""

from __future__ import annotations

import base64
import math
import time
from concurrent.futures import ThreadPoolExecutor, wait
from typing import Annotated, Literal

import cv2
import numpy as np
from fastapi import APIRouter, File, Form, Request, UploadFile
from fastapi.responses import Response

from app.api.deps import MetricsDep, ServiceStateDep, SettingsDep
from app.api.fields import parse_avoid, parse_exclude, parse_intrinsics, parse_roi, parse_transform
from app.api.schemas import (
    ChecksOut,
    ErrorResponse,
    GraspOut,
    GraspResponse,
    InputsUsed,
    ObjectOut,
    PoseOut,
    RectangleOut,
    ScaleOut,
    SizesOut,
)
from app.core.budget import Deadline
from app.core.decode import MAX_DEPTH_SCALE_M, DepthKind, decode_depth, decode_mask, decode_rgb
from app.core.depth_cues import DepthCues
from app.core.detection import DetectedObject, Detection, Grasp
from app.core.detector import GraspDetector
from app.core.gripper import parse_gripper
from app.core.pose import GraspPose, grasp_pose
from app.core.rectangles import GraspRectangle
from app.core.rgbd import CameraIntrinsics, RGBDFrame, clean_depth
from app.core.search import SearchConfig
from app.datasets.render import draw_rectangles
from app.errors import ModelNotLoaded, PoseUnavailable, RequestFieldError, TimeBudgetExceeded, UploadTooLargeError

MIN_ANGLE_STEP_DEG = 1.0

router = APIRouter(tags=["grasp"])
#: Decodes a request's depth, and finds the foreground's depth cues in it, while the request's own thread decodes its
#: colour image (the decoders and most of the cues' work release the GIL).
_DECODE_POOL = ThreadPoolExecutor(max_workers=2, thread_name_prefix="decode-depth")

_ERRORS = {
    413: {"model": ErrorResponse, "description": "An uploaded part is larger than GRASP_MAX_UPLOAD_BYTES."},
    422: {"model": ErrorResponse, "description": "Unusable input (bad image, shapes, fields) or no object found."},
    503: {
        "model": ErrorResponse,
        "description": "No model loaded; every detection slot busy and the queue full (with Retry-After); or the "
        "detection ran past its time budget (GRASP_REQUEST_TIMEOUT_S).",
    },
}


def _read(upload: UploadFile | None, limit: int, what: str) -> bytes | None:
    if upload is None:
        return None
    if upload.size is not None and upload.size > limit:
        raise UploadTooLargeError(f"{what} is larger than {limit} bytes")
    # read(-1) when the size is known: read(n) allocates n bytes first (0.7 ms for the 32 MB limit).
    data = upload.file.read(-1 if upload.size is not None else limit + 1)
    if len(data) > limit:
        raise UploadTooLargeError(f"{what} is larger than {limit} bytes")
    if not data:
        raise RequestFieldError(f"{what} is empty")
    return data


def _depth_and_cues(
    data: bytes,
    *,
    depth_scale: float,
    kind: DepthKind,
    intrinsics: CameraIntrinsics | None,
    max_pixels: int,
    detector: GraspDetector | None,
) -> tuple[np.ndarray, DepthCues | None]:
    """The request's depth, as the frame will hold it, and — when ``detector`` is given (the frame's foreground
    will be found automatically) — its depth cues (:mod:`app.core.depth_cues`), found on this thread while the
    request's own decodes the colour image."""
    depth_m = clean_depth(
        decode_depth(data, depth_scale=depth_scale, kind=kind, intrinsics=intrinsics, max_pixels=max_pixels)
    )
    return depth_m, None if detector is None else detector.depth_cues(depth_m, intrinsics)


def _rectangle_out(r: GraspRectangle) -> RectangleOut:
    return RectangleOut(
        x=r.x, y=r.y, angle_rad=r.angle, opening_px=r.opening_px, jaw_px=r.jaw_px, corners=r.corners().round(2).tolist()
    )


def _checks_out(grasp: Grasp, found: DetectedObject) -> ChecksOut:
    check = grasp.check
    return ChecksOut(
        clearance_m=None if check is None else check.clearance_m,
        neighbour_clearance_m=None if check is None else check.neighbour_clearance_m,
        finger_volume_clearance_m=None if check is None else check.finger_volume_clearance_m,
        hand_clearance_m=None if check is None else check.hand_clearance_m,
        unseen_share=None if check is None else check.unseen_share,
        across_offset_fraction=None if check is None else check.across_offset_fraction,
        width_m=None if check is None else check.width_m,
        antipodal_deg=None if check is None else check.antipodal_deg,
        centre_offset_m=None if check is None else check.centre_offset_m,
        edge_margin_m=None if check is None else check.edge_margin_m,
        squared_turn_deg=None if check is None else check.squared_turn_deg,
        squared_shift_px=None if check is None else check.squared_shift_px,
        vetoed=None if check is None else check.vetoed,
        approach=found.checks_approach,
        skipped=dict(found.checks_skipped),
    )


def _grasp_out(grasp: Grasp, found: DetectedObject) -> GraspOut:
    r = grasp.rectangle
    return GraspOut(
        x=r.x,
        y=r.y,
        angle_rad=r.angle,
        angle_deg=math.degrees(r.angle),
        opening_px=r.opening_px,
        jaw_px=r.jaw_px,
        corners=r.corners().round(2).tolist(),
        probability=grasp.probability,
        ranking_score=grasp.ranking_score,
        forest_probability=grasp.forest_probability,
        first_step_score=grasp.first_step_score,
        execution_probability=grasp.execution_probability,
        answer_probability=grasp.answer_probability,
        recentred=_rectangle_out(grasp.executed),
        checks=_checks_out(grasp, found),
    )


def _pose_out(pose: GraspPose | None) -> PoseOut | None:
    if pose is None:
        return None
    return PoseOut(
        frame_id=pose.frame_id,
        position_m=list(pose.position_m),
        quaternion_xyzw=list(pose.quaternion_xyzw),
        roll_pitch_yaw_rad=list(pose.roll_pitch_yaw_rad),
        approach=list(pose.approach),
        closing_axis=list(pose.closing_axis),
        opening_m=pose.opening_m,
        jaw_m=pose.jaw_m,
    )


def _object_out(
    frame: RGBDFrame,
    found: DetectedObject,
    approach: str,
    transform: np.ndarray | None,
    known: tuple[Grasp, GraspPose | None] | None = None,
) -> ObjectOut:
    """The object's answer; ``known`` is a grasp whose camera-frame pose is already computed (the overall best)."""
    x, y, w, h = cv2.boundingRect(found.mask.view(np.uint8))
    # One bit per pixel: quicker to encode than 8-bit grey, and smaller.
    ok, mask_png = cv2.imencode(".png", found.mask.view(np.uint8) * np.uint8(255), [cv2.IMWRITE_PNG_BILEVEL, 1])
    assert ok  # a uint8 mask always encodes
    if known is not None and known[0] is found.best:
        pose = known[1]
    else:
        try:
            pose = grasp_pose(frame, found.best.executed, approach=approach, camera_to_base=transform)[0]
        except PoseUnavailable:
            pose = None
    return ObjectOut(
        label=found.label,
        bbox=[x, y, x + w, y + h],
        area_px=int(found.mask.sum()),
        mask_png_base64=base64.b64encode(mask_png.tobytes()).decode("ascii"),
        best=_grasp_out(found.best, found),
        pose=_pose_out(pose),
        all_vetoed=found.all_vetoed,
    )


def _scale_and_sizes(detection: Detection) -> tuple[ScaleOut | None, SizesOut | None]:
    chosen = detection.chosen_object
    if chosen is None:
        return None, None
    scale, sizes = chosen.scale, chosen.sizes_frame_px
    scale_out = ScaleOut(
        factor=scale.factor, source=scale.source, mean_chord_px=scale.mean_chord_px, object_depth_m=scale.object_depth_m
    )
    sizes_out = SizesOut(
        source=chosen.sizes.source,
        openings_px=sorted({round(float(o), 2) for o in sizes[:, 0]}),
        jaws_px=sorted({round(float(j), 2) for j in sizes[:, 1]}),
        note=chosen.sizes.note,
    )
    return scale_out, sizes_out


def _png(rgb: np.ndarray) -> bytes:
    ok, encoded = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    assert ok  # encoding a valid uint8 image cannot fail
    return encoded.tobytes()


@router.post(
    "/grasp",
    response_model=GraspResponse,
    responses={**_ERRORS, 200: {"content": {"image/png": {}}, "description": "JSON, or the overlay PNG"}},
    summary="Best grasp rectangle and 7-D gripper pose for one RGB-D frame",
)
def grasp(
    request: Request,
    state: ServiceStateDep,
    settings: SettingsDep,
    metrics: MetricsDep,
    rgb: Annotated[UploadFile, File(description="Colour image, PNG or JPEG.")],
    depth: Annotated[
        UploadFile | None, File(description="Depth: 16-bit PNG (× depth_scale), float32 TIFF in metres, or .npy.")
    ] = None,
    background: Annotated[UploadFile | None, File(description="The empty scene (RGB), for MOG2 foreground.")] = None,
    mask: Annotated[UploadFile | None, File(description="Object mask PNG, non-zero = object.")] = None,
    depth_scale: Annotated[
        float, Form(gt=0, le=MAX_DEPTH_SCALE_M, description="Metres per unit of an integer depth image (0–1].")
    ] = 0.001,
    depth_kind: Annotated[DepthKind, Form(description="'z' (camera z) or 'range' (along each ray).")] = DepthKind.Z,
    intrinsics: Annotated[
        str | None, Form(description="fx,fy,cx,cy; 9 numbers of K; JSON; or a preset such as kinect_v1.")
    ] = None,
    roi: Annotated[str | None, Form(description="x0,y0,x1,y1: search only there.")] = None,
    camera_to_base: Annotated[str | None, Form(description="4x4 camera-to-base transform, 16 numbers.")] = None,
    gripper: Annotated[
        str | None,
        Form(
            description="A preset (rethink_electric, robotiq_2f85, franka_hand) or JSON {max_opening_m, plate_width_m, "
            "finger_depth_m?, min_opening_m?, finger_thickness_m?, hand_length_m?, hand_width_m?, "
            "hand_above_tips_m?} in metres: the searched openings and plate width, converted to pixels at the "
            "object's depth (needs intrinsics and depth), and the fingers' bodies the checks keep clear "
            "(finger_thickness_m: beyond the pads along the closing axis, 0.01 when not given; the hand: the palm "
            "above the fingers, its length along the closing axis, width across and lowest point above the "
            "fingertips, all three or none, checked as checks.hand_clearance_m). Default: the sizes of the training "
            "labels."
        ),
    ] = None,
    max_objects: Annotated[int, Form(ge=1, le=10, description="Objects to search at most, largest first.")] = 3,
    top_k: Annotated[int, Form(ge=1, le=50)] = 5,
    angle_step_deg: Annotated[
        float,
        # At least 1°: the search's work and memory grow as 180 / step, so a tiny step is a denial of service.
        Form(ge=MIN_ANGLE_STEP_DEG, le=90, description="Angle between searched orientations, degrees (1–90)."),
    ] = SearchConfig().angle_step_deg,
    approach: Annotated[Literal["optical_axis", "normal"], Form()] = "optical_axis",
    overlay: Annotated[bool, Form(description="Include the frame with the grasps drawn (PNG).")] = False,
    exclude: Annotated[
        str | None,
        Form(
            description="Rectangles not to answer again, e.g. grasps a robot tried on this scene and failed: groups "
            "of x,y,angle_rad,opening_px,jaw_px (frame pixels, as the answer's), or a JSON list of such lists; at "
            "most 50. A candidate that is the same grasp as one of them (closing axes within 30°, IoU ≥ 0.25) is "
            "left out; 422 (no_object_found) when none is left."
        ),
    ] = None,
    avoid: Annotated[
        str | None,
        Form(
            description="Discs whose grasps are answered last, e.g. around the grasps a robot failed at on a "
            "cluttered table, so that it tries the other objects first: groups of x,y,radius_px (frame pixels), or "
            "a JSON list of such lists; at most 50. Candidates centred inside one are left out unless nothing "
            "executable lies outside them; the answer's avoid says which."
        ),
    ] = None,
    min_probability: Annotated[
        float,
        Form(
            ge=0,
            lt=1,
            description="A floor on the answer's probability, e.g. the one a robot refuses grasps under: candidates "
            "below it are left out before the grasps are ranked and checked, so the answer is the best grasp at or "
            "above it, not one the robot would refuse; 422 (no_object_found) when none is left. 0 (the default): "
            "no floor.",
        ),
    ] = 0.0,
    separate_touching: Annotated[
        bool,
        Form(
            description="Split objects that touch where the depth jumps between them (a cluttered table), so each "
            "is searched and checked against its neighbours; needs depth. Off by default: an object with a tall "
            "step of its own would be split too. With a gripper, the service splits them itself when every "
            "candidate is vetoed (GRASP_SPLIT_WHEN_ALL_VETOED); the answer's touching_split says so."
        ),
    ] = False,
) -> GraspResponse | Response:
    """Upload a frame as multipart form data; get the ranked grasps, the best one's pose and a timing breakdown.

    Send ``Accept: image/png`` to get the overlay image itself instead of JSON.
    """
    start = time.perf_counter()
    deadline = Deadline(settings.request_timeout_s)
    if state.model is None or state.detector is None:
        raise ModelNotLoaded(state.not_ready_reason or "no model loaded")
    limit = settings.max_upload_bytes
    rgb_bytes = _read(rgb, limit, "rgb")
    camera = parse_intrinsics(intrinsics)
    depth_bytes = _read(depth, limit, "depth")
    # The depth decodes on another thread while this one decodes the colour image (both decoders release the GIL),
    # and there the foreground's depth cues are found too, unless the request says where the object is.
    automatic = mask is None and roi is None and background is None
    pending = None
    if depth_bytes is not None:
        pending = _DECODE_POOL.submit(
            _depth_and_cues,
            depth_bytes,
            depth_scale=depth_scale,
            kind=depth_kind,
            intrinsics=camera,
            max_pixels=settings.max_pixels,
            detector=state.detector if automatic else None,
        )
    try:
        rgb_image = decode_rgb(rgb_bytes, max_pixels=settings.max_pixels)  # type: ignore[arg-type]
    except Exception:
        if pending is not None:
            wait([pending])  # the colour image's error is the one reported, as when they decoded in turn
        raise
    if camera is not None:
        camera.check_frame(*rgb_image.shape[:2])
    depth_m, cues = (None, None) if pending is None else pending.result()
    background_bytes = _read(background, limit, "background")
    mask_bytes = _read(mask, limit, "mask")
    frame = RGBDFrame(
        rgb=rgb_image,
        depth_m=depth_m,
        intrinsics=camera,
        background_rgb=None
        if background_bytes is None
        else decode_rgb(background_bytes, max_pixels=settings.max_pixels),
    )
    object_mask = None if mask_bytes is None else decode_mask(mask_bytes, max_pixels=settings.max_pixels)
    if object_mask is not None and object_mask.shape != frame.shape:
        raise RequestFieldError(f"mask shape {object_mask.shape} != rgb shape {frame.shape}")
    region = parse_roi(roi, frame.shape)
    transform = parse_transform(camera_to_base)
    chosen_gripper = parse_gripper(gripper)
    excluded = parse_exclude(exclude, frame.shape)
    avoided = parse_avoid(avoid, frame.shape)
    decode_ms = (time.perf_counter() - start) * 1e3

    search = SearchConfig(angle_step_deg=angle_step_deg, per_opening=settings.search_per_opening)
    try:
        detection = state.detector.detect(
            frame,
            mask=object_mask,
            roi=region,
            top_k=top_k,
            search=search,
            gripper=chosen_gripper,
            max_objects=max_objects,
            deadline=deadline,
            depth_cues=cues,
            exclude=excluded,
            separate_touching=separate_touching,
            avoid=avoided,
            min_probability=min_probability,
        )
    except TimeBudgetExceeded:
        metrics.rejected.labels(reason="time_budget").inc()
        raise
    mark = time.perf_counter()
    pose = pose_base = reason = None
    try:
        pose, pose_base = grasp_pose(frame, detection.best.executed, approach=approach, camera_to_base=transform)
    except PoseUnavailable as error:
        reason = str(error)
    known = (detection.best, pose)
    objects = [_object_out(frame, found, approach, transform, known) for found in detection.objects]
    scale_out, sizes_out = _scale_and_sizes(detection)
    timings = {"decode": round(decode_ms, 3), **detection.timings_ms}
    timings["pose"] = round((time.perf_counter() - mark) * 1e3, 3)
    timings["total"] = round((time.perf_counter() - start) * 1e3, 3)
    metrics.observe_stages(timings)

    wants_png = "image/png" in request.headers.get("accept", "")
    drawing = None
    if overlay or wants_png:
        drawing = _png(draw_rectangles(frame.rgb, [g.executed for g in detection.grasps]))
        if wants_png:
            return Response(content=drawing, media_type="image/png")
    stored = state.model
    chosen = detection.chosen_object
    assert chosen is not None  # the detector always reports the object whose grasps these are
    return GraspResponse(
        best=_grasp_out(detection.best, chosen),
        grasps=[_grasp_out(g, chosen) for g in detection.grasps],
        pose=_pose_out(pose),
        pose_base=_pose_out(pose_base),
        pose_unavailable_reason=reason,
        model=stored.name,
        model_version=stored.version,
        feature_set=stored.model.feature_set_name,
        inputs_used=InputsUsed(
            depth=frame.depth_m is not None,
            background=frame.background_rgb is not None,
            mask=object_mask is not None,
            roi=region is not None,
            intrinsics=camera is not None,
            camera_to_base=transform is not None,
            foreground_source=detection.foreground_source,
        ),
        candidates=detection.candidates,
        touching_split=detection.touching_split,
        avoid=detection.avoid,
        objects=objects,
        scale=scale_out,
        sizes=sizes_out,
        gripper=None if chosen_gripper is None else chosen_gripper.as_dict(),
        timings_ms=timings,
        overlay_png_base64=None if drawing is None else base64.b64encode(drawing).decode("ascii"),
    )
