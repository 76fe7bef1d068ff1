from __future__ import annotations

import pytest

from app.core.features.registry import FEATURE_NAMES, feature_groups, feature_set, group_of


def test_thesis_set_has_2110_unique_names() -> None:
    assert len(FEATURE_NAMES) == 2110
    assert len(set(FEATURE_NAMES)) == 2110
    assert feature_set("thesis-v1").names == FEATURE_NAMES


@pytest.mark.parametrize(
    ("name", "group"),
    [
        ("img.texture.E3S3.top.b07", "img.texture"),
        ("img.colour.Cb.mid.b00", "img.colour"),
        ("img.edge.150.bot.b14", "img.edge"),
        ("img.ratio.edge.060.TB_M.b03", "img.ratio"),
        ("cloud.normal.mid.b11", "cloud.normal"),
        ("cloud.ratio.curvature.B_M.b00", "cloud.ratio"),
        ("vfh.viewpoint.b100", "vfh"),
        ("vfh.theta.b44", "vfh"),
        ("geom.opening_px", "geom"),
    ],
)
def test_example_names_exist_in_their_group(name: str, group: str) -> None:
    assert name in FEATURE_NAMES
    assert group_of(name) == group


def test_group_sizes_follow_the_thesis() -> None:
    sizes = {group: len(indices) for group, indices in feature_groups().items()}
    assert sizes == {
        "img.colour": 2 * 45,
        "img.texture": 9 * 45,
        "img.edge": 6 * 45,
        "img.ratio": 765,
        "cloud.depth": 45,
        "cloud.normal": 45,
        "cloud.curvature": 45,
        "cloud.ratio": 135,
        "vfh": 308,
        "geom": 2,
    }


def test_fpfh_set_swaps_the_descriptor_block() -> None:
    fpfh_set = feature_set("thesis-fpfh-v1")
    assert fpfh_set.size == 2110 - 308 + 33
    assert fpfh_set.names[:1800] == FEATURE_NAMES[:1800]
    assert fpfh_set.names[-2:] == FEATURE_NAMES[-2:]


def test_unknown_feature_set() -> None:
    with pytest.raises(KeyError, match="known: thesis-v1"):
        feature_set("thesis-v9")
