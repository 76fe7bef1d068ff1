from __future__ import annotations

import numpy as np
import pytest
from sklearn.linear_model import LogisticRegression
from sklearn.preprocessing import StandardScaler

from app.core.features.maps import channel_names
from app.core.features.registry import FEATURE_NAMES
from app.core.linear_scorer import ADDITIVE_COLUMNS, StripLinearScorer


def test_additive_columns_are_the_20_channels_histograms_in_map_order() -> None:
    assert ADDITIVE_COLUMNS.size == 20 * 3 * 15
    names = [FEATURE_NAMES[i] for i in ADDITIVE_COLUMNS]
    # Channel k's block of 45 columns names channel k of the maps (image filters, then cloud cues).
    for k, channel in enumerate(channel_names()):
        block = names[45 * k : 45 * (k + 1)]
        assert all(f".{channel}." in name for name in block), channel
        assert block[0].endswith(".top.b00") and block[-1].endswith(".bot.b14")


def test_folded_weights_reproduce_the_standardised_model() -> None:
    rng = np.random.default_rng(0)
    features = rng.random((300, 2110)).astype(np.float32)
    labels = (features[:, ADDITIVE_COLUMNS[:10]].sum(axis=1) > 5).astype(int)
    additive = features[:, ADDITIVE_COLUMNS]
    scaler = StandardScaler().fit(additive)
    model = LogisticRegression(max_iter=2000).fit(scaler.transform(additive), labels)
    scorer = StripLinearScorer.from_standardised(model.coef_[0], model.intercept_[0], scaler.mean_, scaler.scale_)
    expected = model.decision_function(scaler.transform(additive))
    np.testing.assert_allclose(scorer.score(features), expected, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(scorer.score(additive), expected, rtol=1e-4, atol=1e-4)


def test_weights_shape_is_checked() -> None:
    with pytest.raises(ValueError, match="weights must be"):
        StripLinearScorer(weights=np.zeros((17, 3, 15), dtype=np.float32), bias=0.0)
