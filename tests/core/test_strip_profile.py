"""The pad band's profile of a rectangle over an object's mask (app/core/strip_profile.py), on masks of known
shape, and the ranking's second stage over it (app/core/geometric_ranking.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.geometric_ranking import GeometricRanker, fit_geometric_ranker, log_odds
from app.core.strip_profile import FEATURE_NAMES, ObjectShape, columns_along, join_profiles, strip_profiles


@pytest.fixture(scope="module")
def box() -> ObjectShape:
    mask = np.zeros((240, 320), bool)
    mask[100:160, 140:180] = True  # 40 px wide (x), 60 px tall (y); centre (159.5, 129.5)
    return ObjectShape.of(mask)


def _profile(shape: ObjectShape, *rectangles: tuple[float, float, float, float, float]):
    return strip_profiles(shape, np.array(rectangles, dtype=np.float64))


def test_the_run_is_the_objects_width_along_the_axis_and_recentring_moves_onto_its_middle(box) -> None:
    vertical = (159.5, 129.5, math.pi / 2 - 1e-6, 90, 16)
    profile = _profile(box, (160, 130, 0.0, 70, 16), (170, 130, 0.0, 70, 16), vertical)
    assert profile.span_px == pytest.approx([40, 40, 60], abs=1.5)
    recentred = profile.recentred()
    assert recentred[:2, 0] == pytest.approx([159.5, 159.5], abs=1.0)  # both moved onto the middle along x
    assert recentred[1, 1] == pytest.approx(130)  # (not across the axis)
    assert profile.has_run.all()


def test_contacts_square_on_two_sides_are_antipodal_and_across_a_corner_are_not(box) -> None:
    square, corner = _profile(box, (160, 130, 0.0, 70, 16), (160, 130, math.pi / 4, 90, 16)).antipodal_deg
    assert square < 5
    assert corner == pytest.approx(45, abs=8)


def test_profiles_of_parts_joined_row_by_row_are_the_profile_of_all_rows(box) -> None:
    """``join_profiles``: rows sampled in two parts with one ``n_along`` are, field for field, the rows sampled at
    once; parts sampled with other columns, or rows left out, are refused."""
    params = np.array([[160, 130, 0.0, 70, 16], [170, 130, 0.3, 50, 16], [159.5, 129.5, 1.2, 90, 16]], np.float64)
    reach = params[:, 3] * 1.5
    whole = strip_profiles(box, params, reach)
    n_along = columns_along(reach)
    odd, even = np.array([1]), np.array([0, 2])
    parts = [(rows, strip_profiles(box, params[rows], reach[rows], n_along=n_along)) for rows in (odd, even)]
    joined = join_profiles(parts, 3)
    for name in ("pixels", "on_object", "run", "span_px", "shift_px", "antipodal_deg", "features"):
        assert np.array_equal(getattr(joined, name), getattr(whole, name), equal_nan=name != "pixels")
    alone = strip_profiles(box, params[odd], reach[odd])  # its own, shorter band: other columns
    assert alone.pixels.shape[2] != n_along
    with pytest.raises(ValueError, match="sampled differently"):
        join_profiles([parts[1], (odd, alone)], 3)
    with pytest.raises(ValueError, match="cover 2 of 3"):
        join_profiles(parts[1:], 3)
    with pytest.raises(ValueError, match="n_along must be odd"):
        strip_profiles(box, params, reach, n_along=40)


def test_a_rectangle_beside_the_object_has_no_run(box) -> None:
    profile = _profile(box, (260, 130, 0.0, 50, 16))
    assert not profile.has_run[0] and profile.span_px[0] == 0
    assert profile.features[0, FEATURE_NAMES.index("beside")] == 1.0
    np.testing.assert_array_equal(profile.recentred(), profile.params)  # nothing to centre on


def test_the_features_say_how_off_centre_and_how_narrow_a_rectangle_is(box) -> None:
    names = {name: k for k, name in enumerate(FEATURE_NAMES)}
    # Centred and wider than the object; near its lower tip; narrower than the object (jaws drawn on it).
    feature = _profile(box, (160, 130, 0.0, 70, 16), (160, 155, 0.0, 70, 16), (160, 130, 0.0, 30, 16)).features
    assert feature[1, names["offset_major"]] > feature[0, names["offset_major"]] + 0.5  # near a tip
    assert feature[2, names["jaw_overlap"]] > 0.9 > feature[0, names["jaw_overlap"]]  # jaws drawn on the object
    assert feature[2, names["span_ratio"]] > 1.0 > feature[0, names["span_ratio"]]
    assert np.isfinite(feature).all() and feature.shape == (3, len(FEATURE_NAMES))


def test_a_centre_from_depth_moves_the_offsets_not_the_outline(box) -> None:
    moved = box.centred_at(np.array([159.5, 110.0]))
    assert moved.mask is box.mask and moved.axes is box.axes
    a = strip_profiles(box, np.array([[160, 110, 0.0, 70, 16]]))
    b = strip_profiles(moved, np.array([[160, 110, 0.0, 70, 16]]))
    np.testing.assert_array_equal(a.span_px, b.span_px)
    k = FEATURE_NAMES.index("offset_major")
    assert b.features[0, k] < a.features[0, k]


def test_the_second_stage_learns_that_off_centre_candidates_are_wrong() -> None:
    rng = np.random.default_rng(0)
    n = 600
    features = rng.uniform(0, 1, size=(n, len(FEATURE_NAMES)))
    offset = FEATURE_NAMES.index("offset_major")
    blended = rng.uniform(0.2, 0.8, size=n)
    correct = rng.uniform(size=n) < 1 / (1 + np.exp(-(log_odds(blended) + 3 - 6 * features[:, offset])))
    ranker = fit_geometric_ranker(blended, features, correct)
    assert ranker.weights[1 + offset] < -2 and ranker.weights[0] > 0
    scores = ranker.score(blended, features)
    assert scores.shape == (n,) and ((scores > 0) & (scores < 1)).all()
    centred, off = features[:1].copy(), features[:1].copy()
    centred[0, offset], off[0, offset] = 0.0, 1.0
    assert ranker.score(blended[:1], centred)[0] > ranker.score(blended[:1], off)[0]


@pytest.mark.parametrize(
    ("weights", "names"),
    [
        pytest.param(np.zeros(3), FEATURE_NAMES, id="too-few-weights"),
        pytest.param(np.full(1 + len(FEATURE_NAMES), np.nan), FEATURE_NAMES, id="not-finite"),
        pytest.param(np.zeros(1 + len(FEATURE_NAMES)), tuple(reversed(FEATURE_NAMES)), id="other-features"),
    ],
)
def test_a_malformed_second_stage_is_refused(weights: np.ndarray, names: tuple[str, ...]) -> None:
    with pytest.raises(ValueError, match=r"weights|features"):
        GeometricRanker(weights=weights, bias=0.0, feature_names=names)


def test_one_class_cannot_teach_a_second_stage() -> None:
    with pytest.raises(ValueError, match="right and wrong"):
        fit_geometric_ranker(np.full(10, 0.5), np.zeros((10, len(FEATURE_NAMES))), np.ones(10, bool))
