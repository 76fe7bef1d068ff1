"""A typed client of the grasp service, for robot-side code: ``GraspClient(base_url).grasp(rgb, depth, intrinsics)``.

It speaks HTTP only (httpx; never ``app``), so it runs in the simulator's own environment. A frame goes up as the
colour PNG and the depth as ``.npy`` float32 metres (camera z), with the intrinsics as ``fx,fy,cx,cy``. The answer
comes back as frozen dataclasses with numpy arrays: the best grasp's rectangle, and its pose in the camera optical
frame and, given ``camera_to_base``, in the robot's base frame.

Retries: connection errors, timeouts, 429, 502, 503 and 504 are retried with exponential backoff and full jitter,
waiting at least what ``Retry-After`` asks; every other 4xx is raised at once (:mod:`clients.errors`). A request
that is not safe to repeat (``train``) is retried only when it never reached the service (a refused connection)
or was refused before any work (503/429).
"""

from __future__ import annotations

import io
import json
import random
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from email.utils import parsedate_to_datetime
from typing import Any

import cv2
import httpx
import numpy as np
from numpy.typing import NDArray

from clients.errors import MalformedResponse, NoGraspFound, RequestRejected, ServiceError, ServiceUnavailable
from clients.grasp_results import Grasp, GraspResult, Job, Pose

__all__ = ["Grasp", "GraspClient", "GraspResult", "Job", "Pose", "RetryPolicy"]

#: Statuses that mean "not now": retried.
RETRY_STATUSES = frozenset({429, 502, 503, 504})


@dataclass(frozen=True)
class RetryPolicy:
    """Up to ``attempts`` tries; before try k+1 a wait drawn uniformly from [0, min(cap, base · 2^k)] seconds, and
    never less than the answer's ``Retry-After`` (itself capped at ``max_retry_after_s``)."""

    attempts: int = 4
    base_s: float = 0.25
    cap_s: float = 4.0
    max_retry_after_s: float = 30.0

    def __post_init__(self) -> None:
        if self.attempts < 1 or self.base_s < 0 or self.cap_s < 0:
            raise ValueError(f"need attempts ≥ 1 and non-negative waits, got {self}")

    def wait_s(self, retry: int, retry_after_s: float | None, rng: random.Random) -> float:
        """The wait before retry number ``retry`` (0 for the first)."""
        backoff = rng.uniform(0.0, min(self.cap_s, self.base_s * 2.0**retry))
        if retry_after_s is None:
            return backoff
        return max(backoff, min(retry_after_s, self.max_retry_after_s))


def _retry_after_s(response: httpx.Response) -> float | None:
    """``Retry-After`` in seconds (a number of seconds or an HTTP date), or ``None``."""
    value = response.headers.get("retry-after")
    if value is None:
        return None
    try:
        return max(0.0, float(value))
    except ValueError:
        pass
    try:
        return max(0.0, parsedate_to_datetime(value).timestamp() - time.time())
    except (TypeError, ValueError):
        return None


def _error(response: httpx.Response) -> ServiceError:
    try:
        body = response.json()
        code, detail = str(body.get("code", "unknown")), str(body.get("detail", ""))
    except (ValueError, AttributeError):
        code, detail = "unknown", response.text[:200]
    if response.status_code == 422 and code == "no_object_found":
        return NoGraspFound(response.status_code, code, detail)
    if 400 <= response.status_code < 500:
        return RequestRejected(response.status_code, code, detail)
    return ServiceError(response.status_code, code, detail)


def _png(rgb: NDArray[np.uint8]) -> bytes:
    image = np.asarray(rgb)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"rgb must be uint8 (H, W, 3), got {image.dtype} {image.shape}")
    ok, encoded = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    if not ok:
        raise ValueError("rgb could not be encoded as PNG")
    return encoded.tobytes()


def _npy(depth_m: NDArray[np.floating]) -> bytes:
    depth = np.asarray(depth_m, dtype=np.float32)
    if depth.ndim != 2:
        raise ValueError(f"depth must be (H, W) metres, got shape {depth.shape}")
    buffer = io.BytesIO()
    np.save(buffer, depth, allow_pickle=False)
    return buffer.getvalue()


def _numbers(values: Sequence[float] | NDArray[np.floating], size: int, what: str) -> str:
    flat = np.asarray(values, dtype=np.float64).ravel()
    if flat.size != size or not np.isfinite(flat).all():
        raise ValueError(f"{what} must be {size} finite numbers, got {flat.size}")
    return ",".join(repr(float(v)) for v in flat)


class GraspClient:
    """The service at ``base_url``. Give ``http`` to reuse a pooled client (or Starlette's ``TestClient``, which is
    an httpx-style client; its own timeouts then apply), else one is made with ``timeout`` seconds; ``sleep`` and
    ``rng`` are the waits' clock and jitter (tests pass their own)."""

    def __init__(
        self,
        base_url: str,
        *,
        http: httpx.Client | None = None,
        timeout: float = 30.0,
        api_key: str | None = None,
        retry: RetryPolicy | None = None,
        sleep: Callable[[float], None] = time.sleep,
        rng: random.Random | None = None,
    ) -> None:
        self.base_url = base_url.rstrip("/")
        self._owns_http = http is None
        self.http = http if http is not None else httpx.Client(timeout=timeout)
        self.headers = {} if api_key is None else {"X-API-Key": api_key}
        self.retry = retry or RetryPolicy()
        self._sleep = sleep
        self._rng = rng or random.Random()

    def close(self) -> None:
        if self._owns_http:
            self.http.close()

    def __enter__(self) -> GraspClient:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    def _request(self, method: str, path: str, *, idempotent: bool = True, **kwargs: Any) -> httpx.Response:
        """Send, retrying what :data:`RETRY_STATUSES` and transport errors allow; raise on any other error."""
        last_status: int | None = None
        last_problem = ""
        for attempt in range(self.retry.attempts):
            retry_after = None
            try:
                response = self.http.request(method, self.base_url + path, headers=self.headers, **kwargs)
            except httpx.TransportError as error:
                # A request that may have reached the service is repeated only when it is safe to.
                if not idempotent and not isinstance(error, httpx.ConnectError):
                    raise ServiceUnavailable(f"{method} {path}: {type(error).__name__}: {error}") from error
                last_problem = f"{type(error).__name__}: {error}"
            else:
                if response.status_code < 400:
                    return response
                if response.status_code not in RETRY_STATUSES:
                    raise _error(response)
                last_status, last_problem = response.status_code, f"{response.status_code} {response.text[:200]}"
                retry_after = _retry_after_s(response)
            if attempt + 1 < self.retry.attempts:
                self._sleep(self.retry.wait_s(attempt, retry_after, self._rng))
        raise ServiceUnavailable(
            f"{method} {path}: no answer after {self.retry.attempts} tries ({last_problem})", last_status
        )

    def _json(self, response: httpx.Response) -> dict[str, Any]:
        try:
            body = response.json()
        except (json.JSONDecodeError, ValueError) as error:
            raise MalformedResponse(f"{response.request.url}: not JSON ({error})") from error
        if not isinstance(body, dict):
            raise MalformedResponse(f"{response.request.url}: a JSON {type(body).__name__}, not an object")
        return body

    def grasp(
        self,
        rgb: NDArray[np.uint8],
        depth_m: NDArray[np.floating] | None = None,
        intrinsics: Sequence[float] | None = None,
        *,
        camera_to_base: NDArray[np.floating] | None = None,
        gripper: str | Mapping[str, float] | None = None,
        top_k: int = 1,
        max_objects: int | None = None,
        angle_step_deg: float | None = None,
        approach: str | None = None,
        roi: Sequence[int] | None = None,
        exclude: Sequence[Sequence[float]] | None = None,
        separate_touching: bool = False,
        avoid: Sequence[Sequence[float]] | None = None,
        min_probability: float | None = None,
    ) -> GraspResult:
        """The best grasp for one frame: ``rgb`` uint8 (H, W, 3); ``depth_m`` camera z in metres (H, W), NaN or 0
        where unknown; ``intrinsics`` (fx, fy, cx, cy) pixels; ``camera_to_base`` the 4 × 4 transform from the camera
        optical frame to the robot's base; ``gripper`` a preset name or ``{max_opening_m, plate_width_m, …}``;
        ``exclude`` rectangles ``(x, y, angle_rad, opening_px, jaw_px)`` the service must not answer again (grasps
        already tried: :attr:`Grasp.rectangle`); ``separate_touching`` asks the service to split objects that touch
        (a cluttered table); ``avoid`` discs ``(x, y, radius_px)`` whose grasps the service answers only when
        nothing executable lies outside them (the answer's ``avoid`` says which it did); ``min_probability`` a floor
        the service answers at or above (its best grasp the caller will not refuse). Raises :class:`NoGraspFound`
        when the service sees nothing to grasp (or nothing but excluded grasps, or none above the floor)."""
        files = {"rgb": ("rgb.png", _png(rgb), "image/png")}
        data: dict[str, str] = {"top_k": str(top_k), "depth_kind": "z"}
        if depth_m is not None:
            files["depth"] = ("depth.npy", _npy(depth_m), "application/octet-stream")
        if intrinsics is not None:
            data["intrinsics"] = _numbers(intrinsics, 4, "intrinsics (fx, fy, cx, cy)")
        if camera_to_base is not None:
            data["camera_to_base"] = _numbers(camera_to_base, 16, "camera_to_base (4 × 4)")
        if gripper is not None:
            data["gripper"] = gripper if isinstance(gripper, str) else json.dumps(dict(gripper))
        if roi is not None:
            data["roi"] = ",".join(str(int(v)) for v in roi)
        if exclude:
            data["exclude"] = json.dumps([[float(v) for v in rectangle] for rectangle in exclude])
        if separate_touching:
            data["separate_touching"] = "true"
        if avoid:
            data["avoid"] = json.dumps([[float(v) for v in disc] for disc in avoid])
        if min_probability:
            data["min_probability"] = repr(float(min_probability))
        optional = {"max_objects": max_objects, "angle_step_deg": angle_step_deg, "approach": approach}
        data.update({k: str(v) for k, v in optional.items() if v is not None})
        start = time.perf_counter()
        response = self._request("POST", "/grasp", files=files, data=data)
        latency_ms = (time.perf_counter() - start) * 1e3
        body = self._json(response)
        try:
            return GraspResult.from_json(body, latency_ms, response.headers.get("x-request-id"))
        except (KeyError, TypeError, ValueError) as error:
            raise MalformedResponse(f"/grasp answer not as documented: {error}") from error

    def health(self) -> dict[str, Any]:
        return self._json(self._request("GET", "/health"))

    def ready(self) -> bool:
        """Whether the service has a model loaded (``/ready`` 200); ``False`` while it answers 503 or is down."""
        try:
            response = self.http.request("GET", self.base_url + "/ready", headers=self.headers)
        except httpx.TransportError:
            return False
        return response.status_code == 200

    def models(self) -> dict[str, Any]:
        return self._json(self._request("GET", "/models"))

    def model_metadata(self, name: str, version: str) -> dict[str, Any]:
        """A model version's ``metadata.json`` as the service records it (its ``model_fingerprint`` among it)."""
        return self._json(self._request("GET", f"/models/{name}/{version}"))

    def train(
        self,
        dataset_paths: Sequence[str],
        *,
        name: str = "grasp-forest",
        config: Mapping[str, Any] | None = None,
        activate: bool = True,
    ) -> Job:
        """Start a training job on datasets the service may read (its ``GRASP_DATA_ROOTS``)."""
        body = {"dataset_paths": list(dataset_paths), "name": name, "config": dict(config or {}), "activate": activate}
        accepted = self._json(self._request("POST", "/train", json=body, idempotent=False))
        try:
            return self.job(str(accepted["job_id"]))
        except KeyError as error:
            raise MalformedResponse(f"/train answer has no job_id: {accepted}") from error

    def job(self, job_id: str) -> Job:
        body = self._json(self._request("GET", f"/train/{job_id}"))
        try:
            return Job.from_json(body)
        except KeyError as error:
            raise MalformedResponse(f"/train/{job_id} answer not as documented: {error}") from error
