"""What the grasp service answers, as frozen dataclasses with numpy arrays (:mod:`clients.grasp_client` builds
them from the JSON; robot-side code reads them). Units and frames are the API's: pixels in the image (x right,
y down), metres in a pose's ``frame_id``."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True, eq=False)  # numpy fields: == would be ambiguous
class Pose:
    """A 7-D gripper pose: position (metres) and orientation in ``frame_id``; z = approach, y = closing axis."""

    frame_id: str
    position_m: NDArray[np.float64]
    quaternion_xyzw: NDArray[np.float64]
    roll_pitch_yaw_rad: NDArray[np.float64]
    approach: NDArray[np.float64]
    closing_axis: NDArray[np.float64]
    opening_m: float
    jaw_m: float

    @classmethod
    def from_json(cls, body: Mapping[str, Any]) -> Pose:
        def vector(key: str, size: int) -> NDArray[np.float64]:
            value = np.asarray(body[key], dtype=np.float64)
            if value.shape != (size,):
                raise ValueError(f"{key} has shape {value.shape}, not ({size},)")
            return value

        return cls(
            frame_id=str(body["frame_id"]),
            position_m=vector("position_m", 3),
            quaternion_xyzw=vector("quaternion_xyzw", 4),
            roll_pitch_yaw_rad=vector("roll_pitch_yaw_rad", 3),
            approach=vector("approach", 3),
            closing_axis=vector("closing_axis", 3),
            opening_m=float(body["opening_m"]),
            jaw_m=float(body["jaw_m"]),
        )


@dataclass(frozen=True, eq=False)
class Grasp:
    """An oriented grasp rectangle in image pixels (x right, y down); ``corners`` (4, 2), Cornell order;
    ``recentred`` the same rectangle moved onto the object's middle along its closing axis (what the service
    would execute; ``None`` from a service that does not say) and ``checks`` the service's geometric checks of it
    (the API's ``checks`` object: clearance_m, width_m, antipodal_deg, centre_offset_m, vetoed, skipped, …);
    ``ranking_score`` the score the service ranked its candidates by (``None`` where it does not say);
    ``execution_probability`` the service's estimate that the gripper asked for lifts and holds the object (only
    with a gripper and intrinsics; ``None`` otherwise); ``answer_probability`` the service's answer re-ranker's
    estimate, for the grasps it re-ordered (``None`` otherwise)."""

    x: float
    y: float
    angle_rad: float
    opening_px: float
    jaw_px: float
    corners: NDArray[np.float64]
    probability: float
    recentred: Grasp | None = None
    checks: Mapping[str, Any] | None = None
    ranking_score: float | None = None
    execution_probability: float | None = None
    answer_probability: float | None = None

    @property
    def executed(self) -> Grasp:
        """The rectangle to execute: the re-centred one when the service gave it."""
        return self if self.recentred is None else self.recentred

    @property
    def rectangle(self) -> tuple[float, float, float, float, float]:
        """``(x, y, angle_rad, opening_px, jaw_px)``, as the service's ``exclude`` field takes it back."""
        return (self.x, self.y, self.angle_rad, self.opening_px, self.jaw_px)

    @property
    def success_probability(self) -> float:
        """The service's best estimate that executing this grasp succeeds: its ``execution_probability`` when it
        gave one (fitted on a robot's own tries, for the gripper asked for), else its ``probability``."""
        return self.probability if self.execution_probability is None else self.execution_probability

    @classmethod
    def from_json(cls, body: Mapping[str, Any]) -> Grasp:
        corners = np.asarray(body["corners"], dtype=np.float64)
        if corners.shape != (4, 2):
            raise ValueError(f"corners have shape {corners.shape}, not (4, 2)")
        probability = float(body["probability"])
        recentred = body.get("recentred")
        return cls(
            x=float(body["x"]),
            y=float(body["y"]),
            angle_rad=float(body["angle_rad"]),
            opening_px=float(body["opening_px"]),
            jaw_px=float(body["jaw_px"]),
            corners=corners,
            probability=probability,
            recentred=None if recentred is None else cls.from_json({**recentred, "probability": probability}),
            checks=None if body.get("checks") is None else dict(body["checks"]),
            ranking_score=None if body.get("ranking_score") is None else float(body["ranking_score"]),
            execution_probability=None
            if body.get("execution_probability") is None
            else float(body["execution_probability"]),
            answer_probability=None if body.get("answer_probability") is None else float(body["answer_probability"]),
        )


@dataclass(frozen=True)
class GraspResult:
    """The service's answer to one frame. ``latency_ms`` is the round trip as this client saw it (the last try)."""

    best: Grasp
    grasps: tuple[Grasp, ...]
    pose: Pose | None
    pose_base: Pose | None
    pose_unavailable_reason: str | None
    model: str
    model_version: str
    timings_ms: dict[str, float]
    latency_ms: float
    request_id: str | None
    raw: dict[str, Any] = field(repr=False)

    @classmethod
    def from_json(cls, body: Mapping[str, Any], latency_ms: float, request_id: str | None) -> GraspResult:
        return cls(
            best=Grasp.from_json(body["best"]),
            grasps=tuple(Grasp.from_json(g) for g in body["grasps"]),
            pose=None if body.get("pose") is None else Pose.from_json(body["pose"]),
            pose_base=None if body.get("pose_base") is None else Pose.from_json(body["pose_base"]),
            pose_unavailable_reason=body.get("pose_unavailable_reason"),
            model=str(body["model"]),
            model_version=str(body["model_version"]),
            timings_ms={str(k): float(v) for k, v in body.get("timings_ms", {}).items()},
            latency_ms=latency_ms,
            request_id=request_id,
            raw=dict(body),
        )


@dataclass(frozen=True)
class Job:
    """A training job's record as ``/train/{id}`` gives it; ``state`` is queued, running, succeeded, failed or
    cancelled."""

    job_id: str
    state: str
    version: str | None
    error: str | None
    raw: dict[str, Any] = field(repr=False)

    @property
    def finished(self) -> bool:
        return self.state in ("succeeded", "failed", "cancelled")

    @classmethod
    def from_json(cls, body: Mapping[str, Any]) -> Job:
        return cls(
            job_id=str(body["job_id"]),
            state=str(body.get("state", "queued")),
            version=body.get("version"),
            error=body.get("error"),
            raw=dict(body),
        )
