"""What the service holds between requests: the loaded model, or why there is none."""

from __future__ import annotations

from dataclasses import dataclass

from app.core.detector import GraspDetector
from app.store import StoredModel


@dataclass
class ServiceState:
    """Set up by the lifespan. ``model`` stays ``None`` until a model is loaded; ``not_ready_reason`` says why."""

    model: StoredModel | None = None
    not_ready_reason: str = "no model loaded yet"
    detector: GraspDetector | None = None

    @property
    def ready(self) -> bool:
        """Whether the service can answer grasp requests."""
        return self.model is not None
