"""A training worker that stops for a minute between writing a version and renaming it into place, so a test can
kill it mid-publish: ``python -m tests.training.pausing_worker <job folder>``."""

from __future__ import annotations

import sys
import time

from app.store import ModelStore
from app.training.worker import main

if __name__ == "__main__":
    ModelStore._before_rename = lambda self, staging: time.sleep(60)  # type: ignore[method-assign]
    raise SystemExit(main(sys.argv[1:]))
