"""Errors of the robot-side clients, one small hierarchy (the service's own is ``app/errors.py``; clients never
import it)::

    GraspClientError                 anything the client could not do
    ├── ServiceUnavailable           no answer after the retries: connection refused / reset, timeouts, 503, 429
    ├── ServiceError                 the service answered an error (4xx or 5xx not retried); ``status``, ``code``
    │   ├── NoGraspFound             422 no_object_found: nothing graspable in the frame
    │   └── RequestRejected          another 4xx: the request is at fault, retrying will not help
    └── MalformedResponse            a 2xx whose body is not what the API documents
"""

from __future__ import annotations


class GraspClientError(Exception):
    """Root of every error a client raises."""


class ServiceUnavailable(GraspClientError):  # noqa: N818 - the condition's name
    """The service could not be reached, or stayed busy, for every try; ``last_status`` is its last answer's
    status (``None`` when none came)."""

    def __init__(self, message: str, last_status: int | None = None) -> None:
        super().__init__(message)
        self.last_status = last_status


class ServiceError(GraspClientError):
    """The service answered ``status`` with its error body ``{"detail", "code"}``."""

    def __init__(self, status: int, code: str, detail: str) -> None:
        super().__init__(f"{status} {code}: {detail}")
        self.status, self.code, self.detail = status, code, detail


class NoGraspFound(ServiceError):  # noqa: N818
    """The service found nothing to grasp (422 ``no_object_found``)."""


class RequestRejected(ServiceError):  # noqa: N818
    """A 4xx other than ``no_object_found``: the request itself is wrong."""


class MalformedResponse(GraspClientError):  # noqa: N818
    """A success whose body could not be read as the documented answer."""
