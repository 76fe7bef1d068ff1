"""Request and response bodies of the HTTP API."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from app.core.detection import AvoidOutcome, TouchingSplit
from app.store import MODEL_NAME_PATTERN


class HealthResponse(BaseModel):
    """Liveness answer."""

    status: str = Field(examples=["ok"])
    version: str = Field(examples=["0.1.0"])


class ReadyResponse(BaseModel):
    """Readiness answer."""

    ready: bool
    reason: str | None = Field(default=None, examples=["no model in model_store/grasp-forest"])
    model: str | None = Field(default=None, description="Name of the loaded model.", examples=["grasp-forest"])
    model_version: str | None = Field(default=None, examples=["v0001"])
    feature_set: str | None = Field(default=None, examples=["thesis-v1"])


class ErrorResponse(BaseModel):
    """Every 4xx/5xx the service sends on purpose."""

    detail: str = Field(examples=["depth shape (480, 600) != rgb shape (480, 640)"])
    code: str = Field(examples=["frame_shape"])


class RectangleOut(BaseModel):
    """A grasp rectangle, image pixels (x right, y down); angle of the closing axis from +x towards +y."""

    x: float = Field(description="Centre x, pixels.", examples=[318.4])
    y: float = Field(description="Centre y, pixels.", examples=[262.0])
    angle_rad: float = Field(description="Closing-axis angle in [-π/2, π/2), radians.", examples=[1.309])
    opening_px: float = Field(description="Length along the closing axis (jaw opening), pixels.", examples=[54.0])
    jaw_px: float = Field(description="Length across it (plate size), pixels.", examples=[28.0])
    corners: list[list[float]] = Field(description="Four vertices [x, y], Cornell order (v0→v1 = closing axis).")


class ChecksOut(BaseModel):
    """Whether a gripper can execute the grasp (app/core/grasp_checks.py), metres and degrees; null where a check
    was skipped (``skipped`` says why)."""

    clearance_m: float | None = Field(
        description="Signed distance from the fully open fingers (plate width, finger thickness) to the nearest "
        "obstacle on their way down: positive when both fit in free space, negative when one meets something.",
        examples=[0.012],
    )
    neighbour_clearance_m: float | None = Field(
        description="The same, counting only other objects (null when none is near).", examples=[None]
    )
    finger_volume_clearance_m: float | None = Field(
        description="The same signed distance in 3-D: the fingers' volumes against every object point near the "
        "grasp, wherever the camera sees it (a tall neighbour's top, seen obliquely, lies outside the rectangle's "
        "strip); negative vetoes the grasp. Null without a gripper, depth or intrinsics, or when no object point "
        "is near a finger.",
        examples=[0.009],
    )
    hand_clearance_m: float | None = Field(
        default=None,
        description="The gripper's hand above its fingers (the palm and the fingers' roots, when the gripper gives "
        "hand_length_m, hand_width_m and hand_above_tips_m) in 3-D: how far its lowest point stays above the highest "
        "object point under it on the way down, negative when one lies inside it (a taller neighbour where the hand "
        "comes down; GRASP_HAND_VETO vetoes it). Null where skipped, or when no object point is under the hand.",
        examples=[0.021],
    )
    across_offset_fraction: float | None = Field(
        description="How far the grasp's centre line lies from the middle of the object's extent across the closing "
        "axis, over half that extent: 0 through the middle, 1 at the object's end (above 1: the whole extent to one "
        "side), read within 5 cm of the line. With a gripper only; null where skipped.",
        examples=[0.12],
    )
    unseen_share: float | None = Field(
        description="The share (0-1) of the fingers' volumes that another object hides from the camera: space "
        "the volume check cannot see into, and may be that object's own hidden side. 0 with no other object; null "
        "where the volumes were not checked.",
        examples=[0.0],
    )
    width_m: float | None = Field(
        description="The object's width along the closing axis in the strip the pads close on.", examples=[0.048]
    )
    antipodal_deg: float | None = Field(
        description="The larger angle between the closing axis and the object's outline normal at the two contacts "
        "(0: square on two parallel sides; 45: across a corner).",
        examples=[6.0],
    )
    centre_offset_m: float | None = Field(
        description="Lateral distance from the grasp's centre to the centroid of the object's top: with a gripper and "
        "intrinsics, the top of the piece under the grasp's centre, the object's blob cut where touching objects "
        "meet (GRASP_PIECE_CENTRES).",
        examples=[0.011],
    )
    edge_margin_m: float | None = Field(
        description="How far inside the object's edge, across the closing axis, the plates' nearer side closes: "
        "negative when a plate hangs over the edge (the pads squeeze a rim or a corner). Null without a gripper "
        "(it needs the plate's width), depth or intrinsics, or when no point of the object lies between the pads.",
        examples=[0.012],
    )
    squared_turn_deg: float | None = Field(
        default=None,
        description="How far the rectangle to execute (recentred) was turned from the ranked one to square it to "
        "the object's outline, degrees (GRASP_SQUARE_TO_OUTLINE; the checks are of the squared one); null where it "
        "was not squared.",
        examples=[None],
    )
    squared_shift_px: float | None = Field(
        default=None,
        description="How far it was moved across its closing axis for the same, pixels; null where not squared.",
        examples=[None],
    )
    vetoed: str | None = Field(
        description="Why the gripper cannot execute it (null when it can, or without a gripper). A vetoed grasp is "
        "only returned when every candidate was vetoed.",
        examples=[None],
    )
    approach: str | None = Field(
        description="The direction the checks bring the gripper in along: support_normal (top-down onto the table) "
        "or optical_axis; null without the checks in metres.",
        examples=["support_normal"],
    )
    skipped: dict[str, str] = Field(
        description="Checks not made, and why (e.g. no intrinsics, no gripper, one object in the frame).",
        examples=[{"neighbour_clearance_m": "one object in the frame"}],
    )


class GraspOut(BaseModel):
    """One grasp rectangle, image pixels (x right, y down); angle of the closing axis from +x towards +y."""

    x: float = Field(description="Centre x, pixels.", examples=[318.4])
    y: float = Field(description="Centre y, pixels.", examples=[262.0])
    angle_rad: float = Field(description="Closing-axis angle in [-π/2, π/2), radians.", examples=[1.309])
    angle_deg: float = Field(examples=[75.0])
    opening_px: float = Field(description="Length along the closing axis (jaw opening), pixels.", examples=[54.0])
    jaw_px: float = Field(description="Length across it (plate size), pixels.", examples=[28.0])
    corners: list[list[float]] = Field(description="Four vertices [x, y], Cornell order (v0→v1 = closing axis).")
    probability: float = Field(
        description="Probability that the grasp holds: the ranking score through the model's calibration (fitted on "
        "out-of-fold detections in training), so that e.g. 0.5 means right about half the time.",
        examples=[0.91],
    )
    ranking_score: float = Field(
        description="The score that ranks the candidates: the forest's probability blended with a little of the first "
        "step's σ(log-odds) (then, where a model has one, with the rectangle's geometry in a learnt second stage). "
        "Where execution_probability is given, that orders the answer instead.",
        examples=[0.88],
    )
    forest_probability: float = Field(description="The weighted forest's own probability.", examples=[0.93])
    first_step_score: float = Field(description="First-step linear log-odds.", examples=[2.1])
    execution_probability: float | None = Field(
        default=None,
        description="The execution stage's probability that a robot closing there lifts the object (learnt from a "
        "simulated robot's trials over the checks in metres): with a gripper and intrinsics, on a model that has "
        "the stage, the grasps are ordered by it; null where it did not rank them (then ranking_score orders).",
        examples=[0.93],
    )
    answer_probability: float | None = Field(
        default=None,
        description="The answer re-ranker's probability that a robot closing there lifts the object (learnt from a "
        "simulated robot executing each of the service's first answers from the same table state; "
        "GRASP_ANSWER_RERANKER): where it is given, these grasps come first, ordered by it; null for a grasp it did "
        "not re-order, or when no re-ranker is configured.",
        examples=[0.9],
    )
    recentred: RectangleOut = Field(
        description="The rectangle moved along its closing axis onto the middle of the object between its jaws: "
        "what a gripper should execute (the poses are computed for it)."
    )
    checks: ChecksOut


class PoseOut(BaseModel):
    """A 7-D gripper configuration: position, orientation (gripper z = approach, y = closing axis), opening."""

    frame_id: str = Field(examples=["camera_optical"])
    position_m: list[float] = Field(examples=[[0.012, 0.041, 0.712]])
    quaternion_xyzw: list[float] = Field(examples=[[0.0, 0.0, 0.609, 0.793]])
    roll_pitch_yaw_rad: list[float] = Field(examples=[[0.0, 0.0, 1.309]])
    approach: list[float] = Field(examples=[[0.0, 0.0, 1.0]])
    closing_axis: list[float] = Field(examples=[[0.259, 0.966, 0.0]])
    opening_m: float = Field(examples=[0.073])
    jaw_m: float = Field(examples=[0.038])


class InputsUsed(BaseModel):
    """Which inputs the answer used."""

    depth: bool
    background: bool
    mask: bool
    roi: bool
    intrinsics: bool
    camera_to_base: bool
    foreground_source: str = Field(examples=["depth+colour"])


class ScaleOut(BaseModel):
    """How the frame was brought to the model's scale before the search."""

    factor: float = Field(description="Canonical pixels per frame pixel (1: used as it is).", examples=[1.0])
    source: str = Field(description="metric (intrinsics and depth), extent (the object's size), or none.")
    mean_chord_px: float = Field(description="The object's mean chord in frame pixels.", examples=[45.2])
    object_depth_m: float | None = Field(description="The object's median camera z, metres.", examples=[0.98])


class SizesOut(BaseModel):
    """The rectangle sizes the search tried, in frame pixels."""

    source: str = Field(description="gripper (from the request's gripper) or labels (the training labels').")
    openings_px: list[float] = Field(examples=[[19.0, 30.5, 44.1, 66.8]])
    jaws_px: list[float] = Field(examples=[[21.0, 28.4]])
    note: str | None = Field(default=None, description="Why a given gripper could not be used, when it could not.")


class ObjectOut(BaseModel):
    """One object found in the frame, with its best grasp."""

    label: int = Field(description="1 for the primary object (largest and most central), 2, 3 … for the others.")
    bbox: list[int] = Field(description="x0, y0, x1, y1 (x1, y1 exclusive), pixels.", examples=[[280, 210, 352, 300]])
    area_px: int = Field(examples=[4120])
    mask_png_base64: str = Field(description="The object's mask as a 1-bit PNG (non-zero = object), base64.")
    best: GraspOut
    pose: PoseOut | None = Field(description="Its best grasp's pose in the camera optical frame, when available.")
    all_vetoed: bool = Field(
        default=False, description="Every candidate checked was vetoed for the gripper: its grasps say why."
    )


class GraspResponse(BaseModel):
    """The best grasp, the top-k, the pose, and how they were computed."""

    best: GraspOut
    grasps: list[GraspOut] = Field(description="Top-k grasps, best first (the best included).")
    pose: PoseOut | None = Field(description="Best grasp in the camera optical frame; null without depth/intrinsics.")
    pose_base: PoseOut | None = Field(default=None, description="Best grasp in the base frame, with camera_to_base.")
    pose_unavailable_reason: str | None = Field(default=None, examples=[None])
    model: str = Field(examples=["grasp-forest"])
    model_version: str = Field(examples=["v0001"])
    feature_set: str = Field(examples=["thesis-v1"])
    inputs_used: InputsUsed
    candidates: int = Field(description="First-step candidates the forest ranked.", examples=[100])
    touching_split: TouchingSplit = Field(
        default="none",
        description="Whether objects were split where they touch: none; requested (separate_touching); fallback "
        "(every candidate of the unsplit objects was vetoed, and these grasps are the split objects'); "
        "fallback_unused (the fallback split nothing, or found nothing executable: the unsplit answer); "
        "past_reach and past_reach_unused the same, for a best grasp whose object reached past the edge "
        "checks' reach on both sides (GRASP_SPLIT_WHEN_PAST_REACH).",
        examples=["none"],
    )
    avoid: AvoidOutcome | None = Field(
        default=None,
        description="What the request's avoid discs did: null when it sent none; applied (no grasp centred in "
        "them was answered); dropped (nothing executable lay outside them: the answer is the one without them).",
        examples=[None],
    )
    objects: list[ObjectOut] = Field(
        default_factory=list, description="Every object searched (at most max_objects), the primary first."
    )
    scale: ScaleOut | None = Field(default=None, description="How the best grasp's object was scaled for the search.")
    sizes: SizesOut | None = Field(default=None, description="The sizes searched for that object.")
    gripper: dict | None = Field(default=None, description="The gripper the request gave, when it gave one.")
    timings_ms: dict[str, float] = Field(
        description="decode, foreground, view, features, step1, step2, pose, total (server side).",
        examples=[{"decode": 6.1, "foreground": 6.0, "features": 8.2, "step1": 9.5, "step2": 11.0, "total": 41.3}],
    )
    overlay_png_base64: str | None = Field(default=None, description="With overlay=true: the frame with the grasps.")


class ModelVersionOut(BaseModel):
    """One published version of a model, in a listing."""

    version: str = Field(examples=["v0003"])
    active: bool = Field(description="Whether the name's `latest` pointer names this version.")
    created_at: str | None = Field(default=None, description="When it was published (ISO 8601, UTC).")
    feature_set: str | None = None
    artefact_bytes: int | None = None
    training_job: str | None = Field(default=None, description="The /train job that made it, if one did.")


class ModelOut(BaseModel):
    """A model name and its versions, oldest first."""

    name: str = Field(examples=["grasp-forest"])
    active_version: str | None = Field(description="The version `latest` names (null if the pointer is broken).")
    versions: list[ModelVersionOut]


class ModelsResponse(BaseModel):
    """Every model in the store, and the one this replica serves."""

    models: list[ModelOut]
    serving: str | None = Field(description="`name/version` this replica answers /grasp with (null: none loaded).")


class ActivationResponse(BaseModel):
    """The result of an activation: the pointer's old and new version."""

    name: str
    version: str
    previous_version: str | None


class TrainRequest(BaseModel):
    """A training job: which dataset folders (under the data roots), the model name, the config, whether the
    published version becomes the active one."""

    model_config = ConfigDict(extra="forbid")

    dataset_paths: list[str] | None = Field(default=None, max_length=16, examples=[["cornell", "jacquard-more"]])
    dataset_path: str | None = Field(default=None, description="One folder; instead of `dataset_paths`.")
    name: str = Field(default="grasp-forest", pattern=f"^{MODEL_NAME_PATTERN}$", max_length=100)
    config: dict[str, Any] = Field(default_factory=dict, description="TrainingConfig fields; missing ones default.")
    activate: bool = True

    @model_validator(mode="after")
    def _one_way_to_name_the_data(self) -> TrainRequest:
        if (self.dataset_paths is None) == (self.dataset_path is None):
            raise ValueError("give dataset_paths (a list) or dataset_path (one folder), not both or neither")
        return self

    @property
    def paths(self) -> list[str]:
        return self.dataset_paths if self.dataset_paths is not None else [self.dataset_path or ""]


class TrainAccepted(BaseModel):
    """A started job."""

    job_id: str
    status_url: str


class TrainJobOut(BaseModel):
    """A job's record (see `app/training/jobs.py`) and where to poll it."""

    job_id: str
    name: str
    dataset_paths: list[str]
    activate: bool
    scheduler: str | None = Field(description="The Dask scheduler its parallel work ran on (null: the worker's cores).")
    state: Literal["queued", "running", "succeeded", "failed", "cancelled"]
    stages: list[str] = Field(description="The job's stages in order (known once the worker starts).")
    stage: str | None = Field(description="The stage running now.")
    progress: float = Field(ge=0.0, le=1.0, description="Share of the stages done.")
    created_at: str
    started_at: str | None
    ended_at: str | None
    heartbeat_at: str | None
    pid: int | None
    host: str | None
    cancel_requested: bool
    version: str | None = Field(description="The published version, once succeeded.")
    cross_validation: dict[str, Any] | None = Field(
        description="Once succeeded: the recipe's top-1 detection on held-out images (``metric`` says so), by object "
        "(``split``: object) when every image names its object, else by image; ``images``, ``right``, ``top1``, "
        "``per_dataset``, ``folds`` and ``seconds``."
    )
    error: str | None = Field(description="Why it failed or was cancelled.")
    status_url: str
    log_tail: list[str] | None = Field(default=None, description="The log's last lines (GET /train/{job_id}).")


class TrainJobsOut(BaseModel):
    """Recent jobs, most recent first."""

    jobs: list[TrainJobOut]
