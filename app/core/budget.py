"""A request's time budget: a deadline the detector checks between its stages.

Python cannot stop a thread from outside, so the budget is cooperative: each check raises
:class:`app.errors.TimeBudgetExceeded` once the deadline has passed. A check sits between stages (after the
foreground, before and after each object's first step), so a request can overrun its budget by at most the one
stage it was in; the input limits (pixels, angle step, object count) keep any one stage bounded.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from app.errors import TimeBudgetExceeded


@dataclass(frozen=True)
class Deadline:
    """``budget_s`` seconds from construction (monotonic clock); ``None`` means no limit."""

    budget_s: float | None
    started: float = field(default_factory=time.monotonic)

    def __post_init__(self) -> None:
        if self.budget_s is not None and not self.budget_s > 0:
            raise ValueError(f"a time budget must be positive seconds, got {self.budget_s}")

    @property
    def elapsed_s(self) -> float:
        """Seconds since the budget started."""
        return time.monotonic() - self.started

    @property
    def expired(self) -> bool:
        """Whether the budget is spent."""
        return self.budget_s is not None and self.elapsed_s > self.budget_s

    def check(self, stage: str) -> None:
        """Raise :class:`TimeBudgetExceeded` naming ``stage`` (what was about to run) once the budget is spent."""
        if self.expired:
            raise TimeBudgetExceeded(
                f"time budget of {self.budget_s:g} s spent after {self.elapsed_s:.2f} s, before {stage}"
            )


NO_DEADLINE = Deadline(None)
