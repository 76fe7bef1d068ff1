"""The dataset folders the studies of this folder read: Cornell and Jacquard, and any folders named in the
environment variable ``REFINE_EXTRA_DATASETS`` (``:``-separated, e.g. the simulated Baxter's trials)."""

from __future__ import annotations

import os
from pathlib import Path

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def dataset_folders() -> list[Path]:
    extra = [Path(part) for part in os.environ.get("REFINE_EXTRA_DATASETS", "").split(os.pathsep) if part.strip()]
    return [DATA / "cornell", DATA / "jacquard", DATA / "jacquard-more", *extra]
