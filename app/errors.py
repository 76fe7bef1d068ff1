"""Exceptions of the grasp-rectangle service, one documented hierarchy.

Every error the domain raises on purpose is a :class:`GraspError`; ``app/api/errors.py`` maps each family to an
HTTP status in one place, and each class carries the machine-readable ``code`` sent to clients::

    GraspError                          code
    ├── InvalidFrameError               invalid_frame        (the RGB-D input is unusable)
    │   ├── ImageDecodeError            image_decode         (bytes are not a readable image / array)
    │   ├── FrameShapeError             frame_shape          (wrong dimensions, or RGB and depth disagree)
    │   ├── FrameDtypeError             frame_dtype          (wrong element type)
    │   ├── FrameSizeError              frame_size           (absurdly small or large image)
    │   ├── UploadTooLargeError         upload_too_large     (an uploaded part exceeds the size limit)
    │   ├── RequestFieldError           invalid_field        (a form field such as roi or intrinsics is malformed)
    │   │   └── GripperError            invalid_gripper      (unknown preset or implausible gripper sizes)
    │   ├── EmptyDepthError             empty_depth          (no valid depth pixel at all)
    │   ├── IntrinsicsError             invalid_intrinsics   (missing, unknown or implausible camera model)
    │   └── PoseUnavailable             pose_unavailable     (no depth / intrinsics / depth under the grasp)
    ├── InvalidRectangleError           invalid_rectangle    (degenerate or malformed grasp rectangle)
    ├── DatasetError                    dataset_error        (a dataset on disk cannot be read)
    │   ├── DatasetNotFoundError        dataset_not_found
    │   ├── AnnotationFormatError       annotation_format    (a rectangle / grasp / PCD file is malformed)
    │   └── DatasetPathRefused          dataset_path_refused (outside the data roots training may read)
    ├── NoObjectFound                   no_object_found      (nothing to grasp in the frame)
    ├── ModelNotLoaded                  model_not_loaded     (the service has no model yet)
    ├── ServiceBusy                     busy                 (every detection slot and queue place is taken)
    ├── TimeBudgetExceeded              time_budget_exceeded (the request's detection ran past its budget)
    └── ModelStoreError                 model_store_error    (the model store is missing, corrupt or incompatible)
        ├── ModelNotFoundError          model_not_found      (no such model name or version)
        ├── ModelIntegrityError         model_integrity      (artefact altered, truncated or of untrusted types)
        ├── ModelIncompatibleError      model_incompatible   (made by other library or feature-set versions)
        └── ActivationRefused           activation_refused   (a version that fails its checks is not activated)
    TrainingJobError                    training_job_error   (a /train job cannot be started, found or cancelled)
    ├── TrainingJobRunning              training_job_running (one job per model name at a time)
    ├── TrainingJobNotFound             training_job_not_found
    └── TrainingJobFinished             training_job_finished (a finished job cannot be cancelled)
    ApiKeyError                         api_key_error        (the request lacks the operator's key)
    ├── ApiKeyMissing                   api_key_missing      (no X-API-Key header)
    └── ApiKeyInvalid                   api_key_invalid      (a key, but not the configured one)

Later capabilities add leaves under these families rather than new roots.
"""

from __future__ import annotations


class GraspError(Exception):
    """Root of every deliberate error of the service."""

    code: str = "grasp_error"


class InvalidFrameError(GraspError, ValueError):
    """The RGB-D frame (or one of its parts) cannot be used."""

    code = "invalid_frame"


class ImageDecodeError(InvalidFrameError):
    """Bytes could not be decoded as the image or array they claim to be."""

    code = "image_decode"


class FrameShapeError(InvalidFrameError):
    """An array has the wrong number of dimensions/channels, or two arrays disagree in shape."""

    code = "frame_shape"


class FrameDtypeError(InvalidFrameError):
    """An array has an element type the frame does not accept."""

    code = "frame_dtype"


class FrameSizeError(InvalidFrameError):
    """The image is implausibly small or large."""

    code = "frame_size"


class EmptyDepthError(InvalidFrameError):
    """The depth map has no valid (finite, positive) pixel."""

    code = "empty_depth"


class IntrinsicsError(InvalidFrameError):
    """Camera intrinsics are missing, unknown or implausible."""

    code = "invalid_intrinsics"


class InvalidRectangleError(GraspError, ValueError):
    """A grasp rectangle is degenerate (zero size, non-finite) or malformed."""

    code = "invalid_rectangle"


class DatasetError(GraspError):
    """A dataset on disk cannot be read."""

    code = "dataset_error"


class DatasetNotFoundError(DatasetError, FileNotFoundError):
    """The dataset path does not exist or holds no samples."""

    code = "dataset_not_found"


class AnnotationFormatError(DatasetError, ValueError):
    """A rectangle, grasp or point-cloud file does not follow its format."""

    code = "annotation_format"


class DatasetPathRefused(DatasetError, PermissionError):  # noqa: N818 - the condition's name
    """A dataset path lies outside every folder training may read (or training reads none), or gets out of one
    through ``..`` or a symlink."""

    code = "dataset_path_refused"


class NoObjectFound(GraspError):  # noqa: N818 - the domain's name for the condition, not an "Error" suffix
    """The frame shows nothing that could be grasped."""

    code = "no_object_found"


class ModelNotLoaded(GraspError):  # noqa: N818
    """The service has no model loaded."""

    code = "model_not_loaded"


class ServiceBusy(GraspError):  # noqa: N818 - the condition's name
    """Every detection slot is in use and the queue is full (or the wait for a slot ran out): try again later.
    ``retry_after_s`` is the wait the answer's ``Retry-After`` header suggests."""

    code = "busy"

    def __init__(self, message: str, retry_after_s: int) -> None:
        super().__init__(message)
        self.retry_after_s = retry_after_s


class TimeBudgetExceeded(GraspError):  # noqa: N818
    """The detection ran past the request's time budget (``GRASP_REQUEST_TIMEOUT_S``) and was stopped."""

    code = "time_budget_exceeded"


class ModelStoreError(GraspError):
    """The model store is missing, corrupt or holds an incompatible artefact."""

    code = "model_store_error"


class ModelNotFoundError(ModelStoreError):
    """No model of that name, or no such version, in the store."""

    code = "model_not_found"


class ModelIntegrityError(ModelStoreError):
    """The artefact does not match its recorded digest, cannot be parsed, or holds types we do not trust."""

    code = "model_integrity"


class ModelIncompatibleError(ModelStoreError):
    """The artefact was made with library or feature-set versions this build cannot vouch for."""

    code = "model_incompatible"


class PoseUnavailable(InvalidFrameError):  # noqa: N818 - a state, like NoObjectFound
    """No 3-D pose: the frame lacks depth or intrinsics, or the grasp's middle strip has no valid depth."""

    code = "pose_unavailable"


class UploadTooLargeError(InvalidFrameError):
    """An uploaded file is larger than the service accepts."""

    code = "upload_too_large"


class RequestFieldError(InvalidFrameError):
    """A request field (ROI, intrinsics, transform, …) cannot be parsed or is out of range."""

    code = "invalid_field"


class GripperError(RequestFieldError):
    """A gripper description is an unknown preset, or its sizes are not plausible metres."""

    code = "invalid_gripper"


class ActivationRefused(ModelStoreError):  # noqa: N818
    """A version was not made active because its artefact fails the checks a load makes."""

    code = "activation_refused"


class TrainingJobError(GraspError):
    """A training job cannot be started, found or cancelled. ``fields`` join the error body."""

    code = "training_job_error"

    def __init__(self, message: str, **fields: str | None) -> None:
        super().__init__(message)
        self.fields = fields


class TrainingJobRunning(TrainingJobError):  # noqa: N818 - the condition's name
    """A job for this model name is running; ``fields["job_id"]`` names it."""

    code = "training_job_running"


class TrainingJobNotFound(TrainingJobError):  # noqa: N818
    """No job with that id in the store."""

    code = "training_job_not_found"


class TrainingJobFinished(TrainingJobError):  # noqa: N818
    """The job has already finished; there is nothing to cancel."""

    code = "training_job_finished"


class ApiKeyError(GraspError):
    """The request needs the operator's API key (``GRASP_API_KEY``)."""

    code = "api_key_error"


class ApiKeyMissing(ApiKeyError):  # noqa: N818 - the condition's name
    """No ``X-API-Key`` header where one is required."""

    code = "api_key_missing"


class ApiKeyInvalid(ApiKeyError):  # noqa: N818
    """An ``X-API-Key`` header that is not the configured key."""

    code = "api_key_invalid"
