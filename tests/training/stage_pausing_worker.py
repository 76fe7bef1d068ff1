"""A training worker that stops for a minute once it has entered its ``features`` stage, so a test can cancel a
job at a point it is known to be in (a real job may race through its stages before the cancel lands):
``python -m tests.training.stage_pausing_worker <job folder>``."""

from __future__ import annotations

import sys
import time

from app.training import worker

PAUSED_STAGE = "features"

if __name__ == "__main__":
    entered = worker._Worker._on_stage

    def _on_stage(self: worker._Worker, stage: str) -> None:
        entered(self, stage)  # the record says the stage (and the guard is released) before the pause
        if stage == PAUSED_STAGE:
            time.sleep(60)

    worker._Worker._on_stage = _on_stage  # type: ignore[method-assign]
    raise SystemExit(worker.main(sys.argv[1:]))
