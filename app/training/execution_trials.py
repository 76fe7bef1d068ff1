"""The execution stage's data and fit: a robot's trials of a model's candidates, spread over its top twenty.

A folder made by ``python -m clients.baxter_sim.collect --pick spread`` (its ``dataset.json`` says
``"execution_trials": true``) records, per seed, each rectangle tried with the ranking score and the checks the
service answered for it, and whether the simulated Baxter lifted and held the object. The execution stage
(:mod:`app.core.execution_ranking`) is fitted on those records alone; the folder's frames are not the forest's
data (``python -m app.training --execution-trials DIR`` reads it beside the ``--dataset`` folders).

The ranking scores are those of the model that answered the collection: the stage fits what that model's scores
say beside the checks. Training the same recipe on the same data gives the same model (the fingerprint says so),
and :func:`fit_from_trials` records whether it did (``trials_model_matches``).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from app.core.execution_ranking import FEATURE_NAMES, ExecutionRanker, execution_features, fit_execution_ranker
from app.core.gripper import parse_gripper
from app.errors import DatasetError, GripperError

#: Folds of the grouped (by seed) cross-validation that says how well the stage tells lifts from failures.
CV_FOLDS = 5
#: Outcomes that say nothing of the grasp: the arm could not reach the pose (a matter of the robot's base and
#: reach, which a robot's own selection handles: ``clients/grasp_selection.py``), or there was no depth to place it.
NOT_THE_GRASP = ("unreachable", "no_depth")


@dataclass(frozen=True, eq=False)
class ExecutionTrials:
    """Every trial with measured checks whose outcome judged the grasp: ``features`` (n, k), ``lifted`` (n,),
    ``seeds`` (n,) the scene each came from; ``model_fingerprint`` of the model that answered (``None`` when the
    folder does not say); ``skipped``: trials left out, by why (no checks, or an outcome in
    :data:`NOT_THE_GRASP`); ``folders`` they were read from."""

    features: NDArray[np.float64]
    lifted: NDArray[np.bool_]
    seeds: NDArray[np.int64]
    model_fingerprint: str | None
    skipped: dict[str, int]
    folders: tuple[str, ...] = ()


def read_execution_trials(root: Path) -> ExecutionTrials:
    """The trials of one folder; :class:`DatasetError` naming the file when it is not an execution-trials folder or
    a record does not parse."""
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
    )


def read_all_trials(folders: Sequence[Path]) -> ExecutionTrials:
    """The trials of every folder, as one (``model_fingerprint`` ``None`` unless every folder names the same);
    :class:`DatasetError` as :func:`read_execution_trials` raises it. The training job reads them before it trains,
    so a bad folder fails at once."""
    parts = [read_execution_trials(Path(folder)) for folder in folders]
    return ExecutionTrials(
        np.vstack([p.features for p in parts]),
        np.concatenate([p.lifted for p in parts]),
        np.concatenate([p.seeds for p in parts]),
        parts[0].model_fingerprint if len({p.model_fingerprint for p in parts}) == 1 else None,
        {why: sum(p.skipped.get(why, 0) for p in parts) for why in sorted({w for p in parts for w in p.skipped})},
        tuple(f for p in parts for f in p.folders),
    )


def _grouped_auc(trials: ExecutionTrials) -> dict[str, float | None]:
    """Out-of-fold AUC (folds by seed) of the stage and of the ranking score alone: whether the checks add."""
    from sklearn.metrics import roc_auc_score
    from sklearn.model_selection import GroupKFold

    groups = np.unique(trials.seeds)
    if groups.size < CV_FOLDS or trials.lifted.all() or not trials.lifted.any():
        return {"stage": None, "ranking_score_alone": None}
    out = np.full(trials.lifted.size, np.nan)
    for train, test in GroupKFold(n_splits=CV_FOLDS).split(trials.features, trials.lifted, trials.seeds):
        if trials.lifted[train].all() or not trials.lifted[train].any():
            continue
        out[test] = fit_execution_ranker(trials.features[train], trials.lifted[train]).probability(
            trials.features[test]
        )
    known = ~np.isnan(out)
    return {
        "stage": round(float(roc_auc_score(trials.lifted[known], out[known])), 4),
        "ranking_score_alone": round(float(roc_auc_score(trials.lifted, trials.features[:, 0])), 4),
    }


def fit_from_trials(
    trials: ExecutionTrials | Sequence[Path], model_fingerprint: str | None
) -> tuple[ExecutionRanker, dict]:
    """The stage fitted on ``trials`` (or every trial of these folders: :func:`read_all_trials`), and its evidence
    (plain data for the metadata): counts, the grouped CV's AUC, the weights per standard deviation, and whether the
    trials' model is this one."""
    if not isinstance(trials, ExecutionTrials):
        trials = read_all_trials(trials)
    try:
        ranker = fit_execution_ranker(trials.features, trials.lifted)
    except ValueError as error:
        raise DatasetError(f"{', '.join(trials.folders)}: {error}") from error
    evidence = {
        "folders": list(trials.folders),
        "trials": int(trials.lifted.size),
        "lifted": int(trials.lifted.sum()),
        "seeds": int(np.unique(trials.seeds).size),
        "left_out": trials.skipped,
        "features": list(FEATURE_NAMES),
        "weights_per_sd": ranker.describe(),
        "cv_auc_by_seed": _grouped_auc(trials),
        "model_fingerprint_without_stage": model_fingerprint,
        "trials_model_fingerprint": trials.model_fingerprint,
        "trials_model_matches": None
        if trials.model_fingerprint is None or model_fingerprint is None
        else trials.model_fingerprint == model_fingerprint,
    }
    return ranker, evidence
