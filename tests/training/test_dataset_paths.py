from __future__ import annotations

import os
from contextlib import AbstractContextManager, nullcontext
from pathlib import Path

import pytest

from app.datasets.synthetic import write_cornell_folder, write_jacquard_folder
from app.errors import AnnotationFormatError, DatasetError, DatasetNotFoundError, DatasetPathRefused
from app.training.dataset_paths import MAX_DATASETS, check_dataset_path, check_dataset_paths
from tests.factories import make_scene


@pytest.fixture(scope="module")
def tree(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """base/data (the root): cornell/, jacquard/, bad/ (a broken cpos line), empty/, notes.txt, inside -> cornell,
    escape -> ../outside; base/outside/cornell (a dataset the root does not cover)."""
    base = tmp_path_factory.mktemp("paths")
    scenes = [make_scene(seed=s, small=True, n_objects=1) for s in (1, 2)]
    data = base / "data"
    write_cornell_folder(scenes, data / "cornell")
    write_jacquard_folder(scenes, data / "jacquard")
    write_cornell_folder(scenes, data / "bad")
    with (data / "bad" / "pcd0101cpos.txt").open("a") as cpos:
        cpos.write("12.0 oops\n")
    (data / "empty").mkdir()
    (data / "notes.txt").write_text("not a dataset\n")
    write_cornell_folder(scenes, base / "outside" / "cornell")
    os.symlink(data / "cornell", data / "inside")
    os.symlink(base / "outside", data / "escape")
    return base


@pytest.mark.parametrize(
    ("requested", "outcome"),
    [
        pytest.param("data/cornell", nullcontext("cornell"), id="cornell"),
        pytest.param("data/jacquard", nullcontext("jacquard"), id="jacquard"),
        pytest.param("data/inside", nullcontext("cornell"), id="symlink-within-the-root"),
        pytest.param("data/./cornell/", nullcontext("cornell"), id="dot-and-slash"),
        pytest.param("outside/cornell", pytest.raises(DatasetPathRefused, match="outside the data roots"), id="out"),
        pytest.param("data/../outside/cornell", pytest.raises(DatasetPathRefused, match="outside"), id="traversal"),
        pytest.param("/etc", pytest.raises(DatasetPathRefused, match="outside"), id="absolute-elsewhere"),
        pytest.param("data/escape/cornell", pytest.raises(DatasetPathRefused, match="symlink"), id="symlink-escape"),
        pytest.param("data/missing", pytest.raises(DatasetNotFoundError, match="does not exist"), id="missing"),
        pytest.param("data/notes.txt", pytest.raises(DatasetNotFoundError, match="a file"), id="file"),
        pytest.param("data/empty", pytest.raises(DatasetNotFoundError, match="not a Cornell or Jacquard"), id="empty"),
        pytest.param("data/bad", pytest.raises(AnnotationFormatError, match=r"pcd0101cpos\.txt:\d+"), id="bad-line"),
        pytest.param("", pytest.raises(DatasetError, match="not a usable path"), id="empty-string"),
        pytest.param("data/cor\x00nell", pytest.raises(DatasetError, match="not a usable path"), id="nul-byte"),
    ],
)
def test_dataset_paths_are_checked_before_any_job(
    tree: Path, requested: str, outcome: AbstractContextManager[str]
) -> None:
    with outcome as kind:
        checked = check_dataset_path(requested, [Path("data")], base=tree)
        assert checked.kind == kind and checked.samples == 2 and checked.positives > 0
        assert checked.path.is_relative_to((tree / "data").resolve())


def test_outside_paths_are_refused_without_looking_them_up(tree: Path) -> None:
    """A missing path outside the roots is 'outside', never 'does not exist': the disk is not probed for it."""
    with pytest.raises(DatasetPathRefused, match="outside"):
        check_dataset_path("outside/no-such-folder", [Path("data")], base=tree)


def test_no_roots_disables_training(tree: Path) -> None:
    with pytest.raises(DatasetPathRefused, match="GRASP_DATA_ROOTS"):
        check_dataset_path("data/cornell", [], base=tree)


@pytest.mark.parametrize(
    ("requested", "outcome"),
    [
        pytest.param(["data/cornell", "data/jacquard"], nullcontext(2), id="two"),
        pytest.param([], pytest.raises(DatasetError, match="no dataset path"), id="none"),
        pytest.param(["data/cornell", "data/inside"], pytest.raises(DatasetError, match="named twice"), id="twice"),
        pytest.param(["data/cornell"] * (MAX_DATASETS + 1), pytest.raises(DatasetError, match="at most"), id="many"),
    ],
)
def test_a_requests_paths_together(tree: Path, requested: list[str], outcome: AbstractContextManager[int]) -> None:
    with outcome as count:
        assert len(check_dataset_paths(requested, [Path("data")], base=tree)) == count
