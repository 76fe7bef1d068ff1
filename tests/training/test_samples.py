from __future__ import annotations

from collections import defaultdict
from contextlib import nullcontext
from pathlib import Path

import pytest

from app.datasets.opening import open_dataset
from app.datasets.sample import GraspSample
from app.datasets.synthetic import write_cornell_folder, write_jacquard_folder
from app.errors import DatasetError
from app.training.lockbox import LOCKED_OBJECTS, is_locked, split_locked
from app.training.samples import fold_of_samples, load_samples
from tests.factories import make_scene


@pytest.fixture(scope="module")
def folders(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("data")
    cornell = [make_scene(seed=40 + k, n_objects=1, small=True) for k in range(4)]
    write_cornell_folder(cornell, root / "cornell")
    # A locked object name in objects.csv: its images must stay out of development work.
    csv = root / "cornell" / "objects.csv"
    rows = csv.read_text().splitlines()
    rows[1] = rows[1].split(",")[0] + ",hairbrush"
    csv.write_text("\n".join(rows) + "\n")
    write_jacquard_folder([make_scene(seed=50 + k, n_objects=1, small=True) for k in range(2)], root / "jacquard")
    return root / "cornell", root / "jacquard"


@pytest.mark.parametrize(
    ("locked", "images", "has_locked"),
    [("exclude", 5, False), ("only", 1, True), ("include", 6, True)],
)
def test_several_folders_read_together_with_the_lockbox(folders, locked, images: int, has_locked: bool) -> None:
    samples = load_samples(list(folders), locked=locked)
    assert len(samples) == images
    assert any(is_locked(s) for s in samples) == has_locked
    assert {s.dataset for s in samples} == ({"cornell"} if locked == "only" else {"cornell", "jacquard"})
    if locked == "include":  # read side by side, kept in each folder's own order
        in_order = [s.sample_id for folder in folders for s in open_dataset(folder)]
        assert [s.sample_id for s in samples] == in_order


def test_the_lockbox_names_what_was_drawn() -> None:
    assert len(LOCKED_OBJECTS) == 5 and "1d7830c5d0322518d95aa859a460a9ec" in LOCKED_OBJECTS


@pytest.mark.parametrize(
    ("paths", "outcome"),
    [
        (lambda c, j: [c, c], pytest.raises(DatasetError, match="in both")),
        (lambda c, j: [], pytest.raises(DatasetError, match="no dataset")),
        (lambda c, j: [j], nullcontext()),
    ],
)
def test_bad_folder_lists_are_refused(folders, paths, outcome) -> None:
    with outcome:
        load_samples(paths(*folders))


def _sample(sample_id: str, object_id: str, dataset: str) -> GraspSample:
    frame = make_scene(seed=1, small=True).sample.frame
    return GraspSample(sample_id=sample_id, frame=frame, positives=(), object_id=object_id, dataset=dataset)


@pytest.fixture(scope="module")
def many() -> list[GraspSample]:
    cornell = [_sample(f"c{k}", f"obj{k // 3}", "cornell") for k in range(30)]  # 10 objects, 3 images each
    jacquard = [_sample(f"j{k}", f"jac{k // 5}", "jacquard") for k in range(20)]  # 4 objects, 5 views each
    return cornell + jacquard


def test_object_folds_hold_whole_objects_out_of_every_dataset(many) -> None:
    folds = fold_of_samples(many, 5, "object")
    fold_of_object: dict[str, set[int]] = defaultdict(set)
    for sample, fold in zip(many, folds, strict=True):
        fold_of_object[sample.object_id].add(fold)  # type: ignore[index]
    assert all(len(f) == 1 for f in fold_of_object.values()), "an object is split across folds"
    cornell_folds = {f for s, f in zip(many, folds, strict=True) if s.dataset == "cornell"}
    jacquard_folds = [f for s, f in zip(many, folds, strict=True) if s.dataset == "jacquard"]
    assert cornell_folds == set(range(5))
    assert len(set(jacquard_folds)) == 4, "four Jacquard objects in five folds: one held out at a time"
    assert fold_of_samples(many, 5, "object") == folds  # deterministic


def test_image_folds_and_bad_requests(many) -> None:
    folds = fold_of_samples(many, 5, "image")
    assert sorted(set(folds)) == list(range(5)) and max(folds.count(f) for f in range(5)) <= 11
    with pytest.raises(ValueError, match="at least 2"):
        fold_of_samples(many, 1)
    with pytest.raises(ValueError, match="object id"):
        fold_of_samples([_sample("x", "", "cornell"), *many], 5, "object")


def test_split_locked_keeps_the_order(many) -> None:
    locked = _sample("l0", "oats-box", "cornell")
    development, held = split_locked([many[0], locked, many[1]])
    assert [s.sample_id for s in development] == ["c0", "c1"] and [s.sample_id for s in held] == ["l0"]
