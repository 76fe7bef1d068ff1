"""The search's first-step scorer: a linear function of the additive strip histograms.

``score = Σ_{c, s, b} W[c, s, b] · h[c, s, b] + bias`` over the 20 additive channels' (17 image filters, 3 cloud
cues) strip histograms ``h`` (3 strips × 15 bins, in the rectangle's frame). Being linear in per-pixel counts, it
can be summed with integral images for every rectangle at once (:mod:`app.core.features.search_maps`). The weights
are learned as a logistic regression on standardised features, then folded back to raw histogram units here, so
the score is that regression's log-odds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from app.core.features.image_filters import N_BINS
from app.core.features.maps import N_CHANNELS
from app.core.features.registry import FEATURE_NAMES
from app.core.features.strips import STRIPS

#: Columns of the thesis-v1 vector that hold the additive histograms, in (channel, strip, bin) order.
ADDITIVE_COLUMNS: NDArray[np.intp] = np.array(
    [i for i, name in enumerate(FEATURE_NAMES) if name.startswith(("img.", "cloud.")) and ".ratio." not in name]
)


@dataclass(frozen=True, eq=False)
class StripLinearScorer:
    """Linear log-odds over strip histograms: ``weights`` (20, 3, 15) in raw histogram units and ``bias``."""

    weights: NDArray[np.float32]
    bias: float

    def __post_init__(self) -> None:
        if self.weights.shape != (N_CHANNELS, len(STRIPS), N_BINS):
            raise ValueError(f"weights must be ({N_CHANNELS}, {len(STRIPS)}, {N_BINS}), got {self.weights.shape}")

    @classmethod
    def from_standardised(
        cls, coef: NDArray[np.floating], intercept: float, mean: NDArray[np.floating], scale: NDArray[np.floating]
    ) -> StripLinearScorer:
        """Fold a model ``coef · (h − mean) / scale + intercept`` over the 900 additive columns into raw weights."""
        raw = np.asarray(coef, dtype=np.float64) / np.asarray(scale, dtype=np.float64)
        bias = float(intercept - raw @ np.asarray(mean, dtype=np.float64))
        return cls(weights=raw.reshape(N_CHANNELS, len(STRIPS), N_BINS).astype(np.float32), bias=bias)

    def score(self, features: NDArray[np.floating]) -> NDArray[np.float64]:
        """Log-odds (n,) of full thesis-v1 feature vectors (n, 2110) — or of (n, 900) additive columns."""
        x = np.asarray(features)
        additive = x if x.shape[1] == ADDITIVE_COLUMNS.size else x[:, ADDITIVE_COLUMNS]
        return additive.astype(np.float64) @ self.weights.reshape(-1).astype(np.float64) + self.bias
