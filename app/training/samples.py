"""The labelled frames an offline job works on: several dataset folders read together, the locked objects kept out,
and folds that hold whole objects out of every dataset at once."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Literal

from joblib import Parallel, delayed

from app.datasets.opening import open_dataset
from app.datasets.sample import GraspSample
from app.errors import DatasetError
from app.training.lockbox import split_locked

Locked = Literal["exclude", "only", "include"]
Split = Literal["image", "object"]


def load_samples(paths: Sequence[Path], *, locked: Locked = "exclude") -> list[GraspSample]:
    """The samples with at least one positive of every dataset folder in ``paths`` (Cornell or Jacquard, told apart
    automatically), in order; ``locked`` keeps the locked-away objects out (``"exclude"``, the default for every
    development job), keeps only them (``"only"``, for the single lockbox measurement) or keeps everything
    (``"include"``, for the shipped model). Sample ids must be unique across the folders."""
    if not paths:
        raise DatasetError("no dataset folder given")
    samples: list[GraspSample] = []
    seen: dict[str, Path] = {}
    for path in paths:
        dataset = open_dataset(Path(path))
        # Files read and decoded side by side on this machine's threads (PNG/TIFF decoding releases the GIL), in
        # the folder's order.
        loaded = Parallel(n_jobs=-1, require="sharedmem")(delayed(dataset.load)(i) for i in dataset.sample_ids)
        for sample in loaded:
            if sample.sample_id in seen:
                raise DatasetError(f"sample {sample.sample_id!r} is in both {seen[sample.sample_id]} and {path}")
            seen[sample.sample_id] = Path(path)
            if sample.positives:
                samples.append(sample)
    if locked == "include":
        return samples
    development, locked_samples = split_locked(samples)
    return development if locked == "exclude" else locked_samples


def fold_of_samples(samples: Sequence[GraspSample], folds: int, split: Split = "object") -> list[int]:
    """A fold index per sample. ``object``: whole objects per fold, assigned per dataset (largest object first, to
    the fold with the fewest images of that dataset so far, ties to the lowest fold), so every fold holds out objects
    of every dataset while it has enough: a dataset of four objects in five folds is left out one object at a time.
    ``image``: images dealt round-robin per dataset. Deterministic for the same samples."""
    if folds < 2:
        raise ValueError(f"need at least 2 folds, got {folds}")
    if split == "object" and any(not s.object_id for s in samples):
        raise ValueError("object-wise folds need an object id for every image")
    by_dataset: dict[str, dict[str, list[int]]] = defaultdict(lambda: defaultdict(list))
    for index, sample in enumerate(samples):
        group = sample.object_id if split == "object" else sample.sample_id
        by_dataset[sample.dataset][group].append(index)  # type: ignore[index]
    assignment = [0] * len(samples)
    for groups in by_dataset.values():
        load = [0] * folds
        for _, members in sorted(groups.items(), key=lambda item: (-len(item[1]), item[0])):
            fold = min(range(folds), key=lambda f: (load[f], f))
            load[fold] += len(members)
            for index in members:
                assignment[index] = fold
    return assignment
