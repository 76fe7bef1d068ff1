"""Request and response bodies of the HTTP API."""

from __future__ import annotations

from pydantic import BaseModel, Field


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
        description="Probability that the grasp holds, which ranks the grasps: the forest's, blended with a little of "
        "the first step's σ(log-odds).",
        examples=[0.91],
    )
    forest_probability: float = Field(description="The weighted forest's own probability.", examples=[0.93])
    first_step_score: float = Field(description="First-step linear log-odds.", examples=[2.1])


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
    timings_ms: dict[str, float] = Field(
        description="decode, foreground, features, step1, step2, pose, total (server side).",
        examples=[{"decode": 6.1, "foreground": 6.0, "features": 8.2, "step1": 9.5, "step2": 11.0, "total": 41.3}],
    )
    overlay_png_base64: str | None = Field(default=None, description="With overlay=true: the frame with the grasps.")
