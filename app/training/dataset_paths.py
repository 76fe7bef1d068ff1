"""Which dataset folders a training request may name: under a configured data root, after every ``..`` and
symlink is resolved, and readable as a dataset by the readers the training job uses.

The checks run in an order that tells an outsider nothing it should not learn: a path is first compared with the
roots as written (made absolute, ``..`` folded), so a path outside every root is refused (403) before anything is
looked up on disk; only then is it resolved on disk (a symlink that leads out of the roots is refused too, 403),
and only a path inside the roots may be reported missing, a file, or not a dataset (422). The annotations are
parsed at this point (:meth:`check_annotations` of each reader), so a malformed file fails the request with its
file and line rather than a job minutes later.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from app.datasets.jacquard import JacquardDataset
from app.datasets.opening import open_dataset
from app.errors import DatasetError, DatasetNotFoundError, DatasetPathRefused, RequestFieldError

MAX_DATASETS = 16


@dataclass(frozen=True)
class CheckedDataset:
    """A dataset folder a job may read: its resolved path, kind and counts; ``objects`` is the number of distinct
    objects its images show, 0 when some image does not say which."""

    path: Path
    kind: str
    samples: int
    positives: int
    objects: int = 0


def _inside(path: Path, roots: Sequence[Path]) -> bool:
    return any(path == root or path.is_relative_to(root) for root in roots)


def check_dataset_path(requested: str, roots: Sequence[Path], base: Path | None = None) -> CheckedDataset:
    """``requested`` (absolute, or relative to ``base``, default the working directory) checked against ``roots``
    (see the module docstring). Raises :class:`DatasetPathRefused` (outside, or no roots at all),
    :class:`DatasetNotFoundError` (missing, a file, no samples) or :class:`AnnotationFormatError`."""
    if not roots:
        raise DatasetPathRefused("training through the API is disabled: no data roots configured (GRASP_DATA_ROOTS)")
    if not requested or "\x00" in requested or len(requested) > 4096:
        raise DatasetError(f"not a usable path: {requested[:200]!r}")
    base = Path.cwd() if base is None else base
    written = Path(os.path.normpath(base / requested))  # '..' folded as written, before the disk is asked
    lexical_roots = [Path(os.path.normpath(base / root)) for root in roots]
    if not _inside(written, lexical_roots):
        raise DatasetPathRefused(f"{requested} is outside the data roots training may read")
    resolved = written.resolve()
    real_roots = [root.resolve() for root in lexical_roots]
    if not _inside(resolved, real_roots):
        raise DatasetPathRefused(f"{requested} leads outside the data roots through a symlink")
    if not resolved.exists():
        raise DatasetNotFoundError(f"{requested} does not exist")
    if not resolved.is_dir():
        raise DatasetNotFoundError(f"{requested} is a file, not a dataset folder")
    try:
        dataset = open_dataset(resolved)
    except DatasetNotFoundError as error:
        raise DatasetNotFoundError(f"{requested} is not a Cornell or Jacquard dataset: {error}") from None
    positives = dataset.check_annotations()
    kind = "jacquard" if isinstance(dataset, JacquardDataset) else "cornell"
    object_ids = [dataset.object_id(sample_id) for sample_id in dataset.sample_ids]
    objects = len(set(object_ids)) if all(object_ids) else 0
    return CheckedDataset(path=resolved, kind=kind, samples=len(dataset), positives=positives, objects=objects)


def check_dataset_paths(
    requested: Sequence[str], roots: Sequence[Path], base: Path | None = None
) -> list[CheckedDataset]:
    """Every path of a request checked (:func:`check_dataset_path`); at least one, at most ``MAX_DATASETS``, no
    folder twice."""
    if not requested:
        raise DatasetError("no dataset path given")
    if len(requested) > MAX_DATASETS:
        raise DatasetError(f"{len(requested)} dataset paths; at most {MAX_DATASETS}")
    checked = [check_dataset_path(path, roots, base) for path in requested]
    seen: set[Path] = set()
    for dataset in checked:
        if dataset.path in seen:
            raise DatasetError(f"{dataset.path} is named twice")
        seen.add(dataset.path)
    return checked


def check_cv_folds(checked: Sequence[CheckedDataset], folds: int) -> None:
    """Refuse (:class:`RequestFieldError`, 422) ``folds`` that the job's cross-validation could not fill: it
    holds out whole objects per dataset when every dataset names its objects (so no fold may outnumber the largest
    dataset's objects), else whole images (the largest dataset's images)."""
    by_object = all(d.objects for d in checked)
    groups = max(d.objects if by_object else d.samples for d in checked)
    if folds > groups:
        what = "objects" if by_object else "images"
        raise RequestFieldError(
            f"config: cv_folds {folds} is more than the {groups} {what} of the largest dataset; each fold holds out "
            f"whole {what}, so at most {groups} folds"
        )
