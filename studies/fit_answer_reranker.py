"""Fit a re-ranker of the service's first answers on table states where each was executed (issue #32)::

    PYTHONPATH=. .venv/bin/python studies/fit_answer_reranker.py --out RERANKER.json STATES.json [STATES.json …]

``STATES.json``: runs of ``studies/state_candidates.py`` (each state's first answers, every one executed from the
same saved state). One row per executed answer: the features :data:`FEATURES` (the service's own estimates and
checks, as the answer carries them; a missing one reads as its mean, the clearances clipped at
``app.core.execution_ranking.CLEARANCE_CLIP_M``) and whether it lifted. A logistic regression (L2, C = 1) over the
standardised features, the execution stage's form. Prints the weights, each feature's concordance within one state
(of the pairs of a lifted and a failed answer to the same state, the share where the lifted one's value is higher)
and, cross-validated over the tables (five
folds, a fixed shuffle), how many states the answer with the highest score would have lifted against the first
answer, with a 95 % bootstrap interval over the tables. Writes ``RERANKER.json``: ``features``, ``means``,
``scales``, ``weights``, ``bias``, ``answers``, ``min_probability`` (:data:`MIN_PROBABILITY`), the seeds fitted on
and the cross-validated counts: what ``app.core.answer_ranking.AnswerRanker.load`` reads.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.core.answer_ranking import FEATURE_NAMES, answer_features

FEATURES = FEATURE_NAMES
#: The floor of the robot that executed the answers (``clients.robot_client.PollPolicy``'s): it refused those under
#: it, so the re-ranker was fitted on none and re-orders none.
MIN_PROBABILITY = 0.05
FOLDS = 5


def answer_record(rank: int, answer: Any) -> dict[str, Any]:
    """What ``studies/state_candidates.py`` records of one answer (a ``GraspResult``), and the row's source."""
    best = answer.best
    return {
        "rank": rank,
        "probability": best.probability,
        "ranking_score": best.ranking_score,
        "execution_probability": best.execution_probability,
        "rectangle": list(best.rectangle),
        "opening_m": float(answer.pose_base.opening_m),
        "checks": dict(best.checks or {}),
    }


def answer_row(answer: dict[str, Any]) -> list[float]:
    """One recorded answer's features (NaN where missing), as the service's re-ranker reads them."""
    estimates = (answer["execution_probability"], answer["probability"], answer["ranking_score"])
    return answer_features(estimates, answer["checks"])


Rows = tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.int64], NDArray[np.int64]]


def rows(tables: list[dict[str, Any]]) -> Rows:
    """Features, lifted, table index and state index of every executed answer."""
    x, lifted, table_of, state_of = [], [], [], []
    state = 0
    for t, table in enumerate(tables):
        for entry in table["states"]:
            for answer in entry["answers"]:
                x.append(answer_row(answer))
                lifted.append(answer["cause"] == "success")
                table_of.append(t)
                state_of.append(state)
            state += 1
    return np.array(x), np.array(lifted), np.array(table_of), np.array(state_of)


def fit(x: NDArray[np.float64], lifted: NDArray[np.bool_]) -> dict[str, Any]:
    from sklearn.linear_model import LogisticRegression  # (the fit alone: paired_states.py scores without it)

    means = np.nanmean(x, axis=0)
    filled = np.where(np.isnan(x), means, x)
    scales = filled.std(axis=0)
    scales = np.where(scales > 1e-12, scales, 1.0)
    model = LogisticRegression(C=1.0, max_iter=1000).fit((filled - means) / scales, lifted)
    return {"features": list(FEATURES), "means": means.tolist(), "scales": scales.tolist(),
            "weights": model.coef_[0].tolist(), "bias": float(model.intercept_[0])}  # fmt: skip


def score(reranker: dict[str, Any], x: NDArray[np.float64]) -> NDArray[np.float64]:
    means, scales = np.array(reranker["means"]), np.array(reranker["scales"])
    filled = np.where(np.isnan(x), means, x)
    return ((filled - means) / scales) @ np.array(reranker["weights"]) + reranker["bias"]


def within_state_concordance(
    x: NDArray[np.float64], lifted: NDArray[np.bool_], state_of: NDArray[np.int64]
) -> list[tuple[str, float, int]]:
    """Per feature: over the pairs of a lifted and a failed answer of one state, the share where the lifted one's
    value is the higher (ties count half; pairs missing the feature left out), and the pairs counted."""
    out = []
    for column, name in enumerate(FEATURES):
        higher, pairs = 0.0, 0
        for state in np.unique(state_of):
            rows_of = np.flatnonzero(state_of == state)
            good = [x[i, column] for i in rows_of if lifted[i] and np.isfinite(x[i, column])]
            bad = [x[i, column] for i in rows_of if not lifted[i] and np.isfinite(x[i, column])]
            for g in good:
                for b in bad:
                    higher += 1.0 if g > b else 0.5 if g == b else 0.0
                    pairs += 1
        out.append((name, higher / pairs if pairs else float("nan"), pairs))
    return out


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("states", type=Path, nargs="+")
    args = parser.parse_args(argv)
    tables = [t for path in args.states for t in json.loads(path.read_text())["tables"]]
    x, lifted, table_of, state_of = rows(tables)
    shuffled = np.random.default_rng(0).permutation(len(tables))
    per_table: dict[int, list[tuple[bool, bool]]] = {}
    for part in np.array_split(shuffled, FOLDS):
        test = np.isin(table_of, part)
        model = fit(x[~test], lifted[~test])
        scores = score(model, x)
        for state in np.unique(state_of[test]):
            rows_of = np.flatnonzero(state_of == state)  # answers in rank order, the first first
            best = rows_of[int(np.argmax(scores[rows_of]))]
            per_table.setdefault(int(table_of[rows_of[0]]), []).append((bool(lifted[best]), bool(lifted[rows_of[0]])))
    chosen = sum(c for s in per_table.values() for c, _ in s)
    first = sum(f for s in per_table.values() for _, f in s)
    states = sum(len(s) for s in per_table.values())
    rng = np.random.default_rng(1)
    keys = np.array(sorted(per_table))
    draws = []
    for _ in range(5000):
        sample = [per_table[int(k)] for k in rng.choice(keys, keys.size)]
        n = sum(len(s) for s in sample)
        draws.append(100.0 * sum(c - f for s in sample for c, f in s) / n)
    low, high = np.percentile(draws, [2.5, 97.5])
    reranker = fit(x, lifted)
    reranker.update(
        answers=max(int(json.loads(path.read_text())["answers"]) for path in args.states),
        min_probability=MIN_PROBABILITY,
        seeds=sorted(int(t["seed"]) for t in tables),
        rows=int(lifted.size),
        cross_validated={
            "states": states,
            "chosen_lifted": chosen,
            "first_lifted": first,
            "difference_points_95ci": [round(float(low), 1), round(float(high), 1)],
        },
    )
    concordance = within_state_concordance(x, lifted, state_of)
    print("feature                      weight  within one state: lifted answer's value higher, of pairs")
    for (name, share, pairs), weight in zip(concordance, reranker["weights"], strict=True):
        print(f"{name:28s} {weight:+.3f}  {share:.3f} of {pairs}")
    print(f"{lifted.size} answers in {states} states on {len(tables)} tables; cross-validated over the tables: the "
          f"highest score lifted {chosen}, the first answer {first} ({100.0 * (chosen - first) / states:+.1f} points, "
          f"95 % bootstrap [{low:+.1f}, {high:+.1f}])")  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(reranker, indent=1))


if __name__ == "__main__":
    main(sys.argv[1:])
