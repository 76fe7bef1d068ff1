"""The execution stage's data and fit: a robot's trials of a model's candidates, spread over its top twenty.

A folder made by ``python -m clients.baxter_sim.collect --pick spread`` (its ``dataset.json`` says
``"execution_trials": true``) records, per seed, each rectangle tried with the ranking score and the checks the
service answered for it, and whether the simulated Baxter lifted and held the object. The execution stage
(:mod:`app.core.execution_ranking`) is fitted on those records alone; the folder's frames are not the forest's
data (``python -m app.training --execution-trials DIR`` reads it beside the ``--dataset`` folders).

The ranking scores are those of the model that answered the collection: the stage fits what that model's scores
say beside the checks. A check added to the service after a folder was recorded (:data:`RECHECKED`:
``edge_margin_m``, ``across_offset_fraction``) is computed, when the stage is to read it, from the record's own
frame as the service computes it (its automatic foreground, :class:`app.core.grasp_checks.GraspChecker` with the
folder's gripper); the checks the record holds are kept as they are. Training the same recipe on the same data
gives the same model (the fingerprint says so), and :func:`fit_from_trials` records whether it did
(``trials_model_matches``).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from app.core.execution_ranking import (
    FEATURES_BEFORE_EDGE_MARGIN,
    ExecutionRanker,
    execution_features,
    fit_execution_ranker,
)
from app.core.gripper import Gripper, parse_gripper
from app.errors import DatasetError, GraspError, GripperError

#: Folds of the grouped (by seed) cross-validation that says how well the stage tells lifts from failures.
CV_FOLDS = 5
#: Outcomes that say nothing of the grasp: the arm could not reach the pose (a matter of the robot's base and
#: reach, which a robot's own selection handles: ``clients/grasp_selection.py``), or there was no depth to place it.
NOT_THE_GRASP = ("unreachable", "no_depth")
#: Checks a record made before they existed lacks, computed from its frame when read.
RECHECKED = ("edge_margin_m", "across_offset_fraction")


@dataclass(frozen=True, eq=False)
class ExecutionTrials:
    """Every trial with measured checks whose outcome judged the grasp: ``features`` (n, k), ``lifted`` (n,),
    ``seeds`` (n,) the scene each came from; ``model_fingerprint`` of the model that answered (``None`` when the
    folder does not say); ``skipped``: trials left out, by why (no checks, or an outcome in
    :data:`NOT_THE_GRASP`); ``folders`` they were read from; ``rechecked``: trials whose :data:`RECHECKED` checks
    were computed from their frames."""

    features: NDArray[np.float64]
    lifted: NDArray[np.bool_]
    seeds: NDArray[np.int64]
    model_fingerprint: str | None
    skipped: dict[str, int]
    folders: tuple[str, ...] = ()
    rechecked: int = 0


def _recheck(root: Path, sample_id: str, trials: list[dict], gripper: Gripper) -> int:
    """Fill in the :data:`RECHECKED` checks that ``trials`` (of frame ``sample_id``) lack, computed on the folder's
    frame; returns how many trials were; :class:`DatasetError` when the frame cannot be read."""
    from app.core.foreground import find_foreground
    from app.core.grasp_checks import GraspChecker
    from app.core.strip_profile import ObjectShape
    from app.datasets.cornell import CornellDataset

    lacking = [t for t in trials if any(name not in t["checks"] for name in RECHECKED)]
    if not lacking:
        return 0
    try:
        frame = CornellDataset(root).load(sample_id).frame
        foreground = find_foreground(frame)
    except (GraspError, OSError) as error:
        raise DatasetError(f"{root / sample_id}: its frame is needed for {', '.join(RECHECKED)} ({error})") from error
    params = np.array([[t["x"], t["y"], t["angle_rad"], t["opening_px"], t["jaw_px"]] for t in lacking], dtype=float)
    checker = GraspChecker(frame, ObjectShape.of(foreground.mask), foreground.objects, gripper)
    for trial, check in zip(lacking, checker.check(params).checks, strict=True):
        trial["checks"] = {**{name: getattr(check, name) for name in RECHECKED}, **trial["checks"]}
    return len(lacking)


def read_execution_trials(root: Path, recheck: bool = False) -> ExecutionTrials:
    """The trials of one folder (with ``recheck``, the :data:`RECHECKED` checks a record lacks computed from its
    frame; else they read as not measured); :class:`DatasetError` naming the file when it is not an execution-trials
    folder, a record does not parse, or a frame to recheck cannot be read."""
    description_path = root / "dataset.json"
    try:
        description = json.loads(description_path.read_text())
    except (OSError, ValueError) as error:
        raise DatasetError(f"{description_path}: not a trials folder ({error})") from error
    if description.get("execution_trials") is not True:
        raise DatasetError(
            f"{description_path}: not execution trials (made by `python -m clients.baxter_sim.collect --pick spread`, "
            'its dataset.json says "execution_trials": true)'
        )
    try:
        # A preset name, or the JSON of its sizes (``collect --gripper``), as the API reads the field.
        gripper = parse_gripper(str(description.get("gripper") or "rethink_electric"))
    except GripperError as error:
        raise DatasetError(f"{description_path}: gripper: {error}") from error
    assert gripper is not None  # (a non-empty text always names one)
    rows: list[NDArray[np.float64]] = []
    lifted: list[bool] = []
    seeds: list[int] = []
    skipped: dict[str, int] = {}
    rechecked = 0
    for path in sorted(root.glob("pcd[0-9][0-9][0-9][0-9].json")):
        try:
            record = json.loads(path.read_text())
            trials = []
            for trial in record["trials"]:
                if not trial.get("checks") or trial.get("ranking_score") is None:
                    why = "no checks"
                elif trial["cause"] in NOT_THE_GRASP:
                    why = str(trial["cause"])
                else:
                    trials.append(trial)
                    continue
                skipped[why] = skipped.get(why, 0) + 1
            if not trials:
                continue
            rechecked += _recheck(root, path.stem, trials, gripper) if recheck else 0
            features = execution_features(
                [float(t["ranking_score"]) for t in trials], [dict(t["checks"]) for t in trials], gripper.max_opening_m
            )
            outcomes = [t["cause"] == "success" for t in trials]
            seed = int(record["seed"])
        except (OSError, ValueError, KeyError, TypeError) as error:
            raise DatasetError(f"{path}: unreadable trial record ({error})") from error
        rows.append(features)
        lifted.extend(outcomes)
        seeds.extend([seed] * len(outcomes))
    if not rows:
        raise DatasetError(f"{root}: no trial with the service's checks and ranking score")
    service = description.get("service") or {}
    fingerprint = service.get("model_fingerprint") if isinstance(service, dict) else None
    return ExecutionTrials(
        np.vstack(rows),
        np.asarray(lifted, dtype=bool),
        np.asarray(seeds, dtype=np.int64),
        fingerprint,
        skipped,
        (str(root),),
        rechecked,
    )


def read_all_trials(folders: Sequence[Path], recheck: bool = False) -> ExecutionTrials:
    """The trials of every folder, as one (``model_fingerprint`` ``None`` unless every folder names the same);
    ``recheck`` and :class:`DatasetError` as :func:`read_execution_trials` has them. The training job reads them
    before it trains, so a bad folder fails at once."""
    parts = [read_execution_trials(Path(folder), recheck) for folder in folders]
    return ExecutionTrials(
        np.vstack([p.features for p in parts]),
        np.concatenate([p.lifted for p in parts]),
        np.concatenate([p.seeds for p in parts]),
        parts[0].model_fingerprint if len({p.model_fingerprint for p in parts}) == 1 else None,
        {why: sum(p.skipped.get(why, 0) for p in parts) for why in sorted({w for p in parts for w in p.skipped})},
        tuple(f for p in parts for f in p.folders),
        sum(p.rechecked for p in parts),
    )


def needs_recheck(names: Sequence[str]) -> bool:
    """Whether a stage of the features ``names`` reads a check that older records lack (:data:`RECHECKED`)."""
    return any(name in RECHECKED for name in names)


def grouped_auc(trials: ExecutionTrials, names: Sequence[str]) -> dict[str, float | None]:
    """Out-of-fold AUC (folds by seed) of a stage of the features ``names`` and of the ranking score alone: whether
    the checks add."""
    from sklearn.metrics import roc_auc_score
    from sklearn.model_selection import GroupKFold

    groups = np.unique(trials.seeds)
    if groups.size < CV_FOLDS or trials.lifted.all() or not trials.lifted.any():
        return {"stage": None, "ranking_score_alone": None}
    out = np.full(trials.lifted.size, np.nan)
    for train, test in GroupKFold(n_splits=CV_FOLDS).split(trials.features, trials.lifted, trials.seeds):
        if trials.lifted[train].all() or not trials.lifted[train].any():
            continue
        fitted = fit_execution_ranker(trials.features[train], trials.lifted[train], names=tuple(names))
        out[test] = fitted.probability(trials.features[test])
    known = ~np.isnan(out)
    return {
        "stage": round(float(roc_auc_score(trials.lifted[known], out[known])), 4),
        "ranking_score_alone": round(float(roc_auc_score(trials.lifted, trials.features[:, 0])), 4),
    }


def fit_from_trials(
    trials: ExecutionTrials | Sequence[Path],
    model_fingerprint: str | None,
    names: Sequence[str] = FEATURES_BEFORE_EDGE_MARGIN,
) -> tuple[ExecutionRanker, dict]:
    """The stage of the features ``names`` (the default: v0009's five) fitted on ``trials`` (or every trial of these
    folders, rechecked where ``names`` need it: :func:`read_all_trials`), and its evidence (plain data for the
    metadata): counts, the features, the grouped CV's AUC, the weights per standard deviation, and whether the
    trials' model is this one."""
    if not isinstance(trials, ExecutionTrials):
        trials = read_all_trials(trials, recheck=needs_recheck(names))
    try:
        ranker = fit_execution_ranker(trials.features, trials.lifted, names=tuple(names))
    except ValueError as error:
        raise DatasetError(f"{', '.join(trials.folders)}: {error}") from error
    evidence = {
        "folders": list(trials.folders),
        "trials": int(trials.lifted.size),
        "lifted": int(trials.lifted.sum()),
        "seeds": int(np.unique(trials.seeds).size),
        "left_out": trials.skipped,
        "rechecked": trials.rechecked,
        "features": list(ranker.feature_names),
        "weights_per_sd": ranker.describe(),
        "cv_auc_by_seed": grouped_auc(trials, ranker.feature_names),
        "model_fingerprint_without_stage": model_fingerprint,
        "trials_model_fingerprint": trials.model_fingerprint,
        "trials_model_matches": None
        if trials.model_fingerprint is None or model_fingerprint is None
        else trials.model_fingerprint == model_fingerprint,
    }
    return ranker, evidence
