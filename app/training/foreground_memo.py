"""Each training frame's automatic foreground, found once for the whole training run.

A training run asks for a frame's foreground up to five times: for the context features of its rows in each of the
three rounds of rows, and for the search's candidates in the two search rounds. The automatic foreground depends
only on the frame and the cues (:func:`app.core.foreground.find_foreground`), so the memo finds it the first time
and hands back the same masks after, which is what finding it again gives, bit for bit. It keeps the object masks
as bytes and the object labels in the smallest integer type that holds them: about 0.6 MB for a 640 × 480 frame,
a third of what the :class:`Foreground` itself holds.
"""

from __future__ import annotations

from collections.abc import Hashable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from app.core.features.maps import Region
from app.core.foreground import Foreground, ForegroundConfig, ForegroundSource, find_foreground
from app.core.rgbd import RGBDFrame
from app.errors import NoObjectFound


@dataclass(frozen=True, eq=False)
class _Kept:
    """One frame's automatic foreground: ``labels`` (0 none, 1 the primary object, 2 … the others) and ``objects``
    (every object-like component); the primary object's mask is ``labels == 1``."""

    labels: NDArray[np.integer]
    objects: NDArray[np.bool_]
    region: Region
    source: ForegroundSource

    def foreground(self) -> Foreground:
        labels = self.labels.astype(np.int32)
        return Foreground(mask=labels == 1, region=self.region, source=self.source, objects=self.objects, labels=labels)


class ForegroundMemo:
    """The automatic foreground (no mask, no ROI) of the frames of one training run, under one set of cues.

    Keys name frames: a key must stand for the same frame for the memo's life (training uses the frame's index and
    whether it is the mirrored copy). Threads may ask for different keys at once. A memo pickled (sent to a Dask
    worker with the rows' tasks, :mod:`app.training.backend`) arrives empty: a copy there could not be shared back,
    and every task would carry all the masks found so far."""

    def __init__(self, config: ForegroundConfig | None = None) -> None:
        self.config = config
        self._kept: dict[Hashable, _Kept | None] = {}

    def __getstate__(self) -> dict:
        return {"config": self.config}

    def __setstate__(self, state: dict) -> None:
        self.config, self._kept = state["config"], {}

    def find(self, key: Hashable, frame: RGBDFrame) -> Foreground:
        """``frame``'s foreground, found the first time ``key`` is asked for; raises :class:`NoObjectFound` (every
        time) when there is none."""
        if key not in self._kept:
            try:
                found = find_foreground(frame, config=self.config)
            except NoObjectFound:
                self._kept[key] = None
                raise
            if found.labels is None:  # the automatic sources always number their objects
                raise AssertionError(f"the automatic foreground ({found.source}) came without object labels")
            small = np.uint8 if found.n_objects <= np.iinfo(np.uint8).max else np.int32
            self._kept[key] = _Kept(found.labels.astype(small), found.objects, found.region, found.source)
            return found
        kept = self._kept[key]
        if kept is None:
            raise NoObjectFound(f"no object found in frame {key!r} (found before)")
        return kept.foreground()

    def __len__(self) -> int:
        return len(self._kept)
