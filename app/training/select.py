"""The thesis's model-selection study (its chapter 4) on our training rows.

    python -m app.training.select --dataset ../shared/data/cornell [--out reports/selection] [--quick]

Rows are the training job's (labelled and mined rectangles, mirrored copies in training only), all 2110 features;
5-fold CV grouped by image; every model is scored on the held-out fold's un-mirrored rows. Models:

* SVM — linear (liblinear ``LinearSVC``: the kernel solver is far slower on 2110 features for the same model),
  degree-3 polynomial and RBF (``SVC``), on standardised features;
* decision tree — gini / entropy × all / 46 / 11 features per split;
* AdaBoost (SAMME, depth-1 trees) — 32 … 1024 estimators, evaluated at each size from one 1024-estimator fit
  (``staged_decision_function``);
* random forest (scikit-learn, bootstrap) and the weighted forest (:mod:`app.core.forest`, thesis configuration:
  no bootstrap, held-out tree accuracy) — 32 … 1024 trees × gini / entropy × 46 / 11 features, each size being
  the first n trees of one 1024-tree fit; the weighted forest is read with ``none``, ``accuracy`` and ``thesis``
  weights on the *same* trees, so weighting is compared on equal terms.

For ensembles evaluated from one larger fit, ``fit_s`` is the big fit's time pro-rated by size (forests grow
independent trees, AdaBoost adds them one by one) and says so in the ``fit_timing`` column.

Per model: the six estimates of the thesis — CV score (= accuracy on the held-out folds), accuracy, F1, precision,
recall, ROC AUC — and fit / predict time. The thesis's performance metric is ``Z = α·ē + β·c`` with ē the mean of
the six estimates and α = 1; the thesis leaves the time term c ambiguous, so here ``c = t_min / t`` with t the
model's fit + predict time per fold and t_min the fastest model's (c = 1 for the fastest, → 0 for slow ones):
faster scores higher. β is swept 1…11. Oshiro et al.'s density metrics of the training set are reported with
``a`` features, ``c`` classes and ``n`` rows: D1 = log_a n and D2 = log_a (n / c) (these reproduce the thesis's
1.112 and 1.022 from its a = 2110, c = 2, n = 5000), and D3 = log_a ((n + 1) / (c + 1)), our reading of the third
(it gives 0.969 for the thesis's counts, against the 0.962 it reports).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from joblib import Parallel, delayed
from sklearn.base import clone
from sklearn.ensemble import AdaBoostClassifier, RandomForestClassifier
from sklearn.metrics import (
    accuracy_score,
    confusion_matrix,
    f1_score,
    precision_score,
    recall_score,
    roc_auc_score,
    roc_curve,
)
from sklearn.model_selection import GroupKFold
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC, LinearSVC
from sklearn.tree import DecisionTreeClassifier

from app.core.forest import WeightedRandomForestClassifier
from app.datasets.opening import open_dataset
from app.errors import GraspError
from app.training.labelled_features import LabelledFeatures, training_rows

FULL_SIZES = (32, 64, 128, 256, 512, 1024)
QUICK_SIZES = (8, 16)
ESTIMATES = ("cv_score", "accuracy", "f1", "precision", "recall", "roc_auc")
BETAS = tuple(range(1, 12))


@dataclass(frozen=True)
class Candidate:
    """One model family to fit per fold; ``sizes`` > () means an ensemble read at several sizes."""

    name: str
    estimator: Any
    sizes: tuple[int, ...] = ()


def candidates(quick: bool, seed: int) -> list[Candidate]:
    """The study's grid (a small one with ``quick``)."""
    sizes = QUICK_SIZES if quick else FULL_SIZES
    top = max(sizes)
    out = [
        Candidate("svm linear", make_pipeline(StandardScaler(), LinearSVC(C=0.01, max_iter=5000, random_state=seed)))
    ]
    if not quick:
        out += [
            Candidate("svm poly3", make_pipeline(StandardScaler(), SVC(kernel="poly", degree=3))),
            Candidate("svm rbf", make_pipeline(StandardScaler(), SVC(kernel="rbf"))),
        ]
    for criterion in ("gini", "entropy"):
        for features, label in ((None, "all"), (46, "46"), (11, "11")):
            if quick and label == "46":
                continue
            out.append(
                Candidate(
                    f"tree {criterion} {label}",
                    DecisionTreeClassifier(criterion=criterion, max_features=features, random_state=seed),
                )
            )
    out.append(
        Candidate(
            "adaboost",
            AdaBoostClassifier(DecisionTreeClassifier(max_depth=1), n_estimators=top, random_state=seed),
            sizes,
        )
    )
    for criterion in ("gini",) if quick else ("gini", "entropy"):
        for features in (11,) if quick else (46, 11):
            out.append(
                Candidate(
                    f"rf {criterion} {features}",
                    RandomForestClassifier(
                        top, criterion=criterion, max_features=features, random_state=seed, n_jobs=1
                    ),
                    sizes,
                )
            )
            out.append(
                Candidate(
                    f"wrf {criterion} {features}",
                    WeightedRandomForestClassifier(
                        top, criterion=criterion, max_features=features, weighting="thesis", random_state=seed, n_jobs=1
                    ),
                    sizes,
                )
            )
    return out


def _scores(model: Any, X: np.ndarray) -> np.ndarray:
    if hasattr(model, "predict_proba"):
        return model.predict_proba(X)[:, 1]
    return model.decision_function(X)


def _forest_prefix_scores(forest: RandomForestClassifier, X: np.ndarray, size: int) -> np.ndarray:
    return np.mean([tree.predict_proba(X)[:, 1] for tree in forest.estimators_[:size]], axis=0)


def _run_fold(candidate: Candidate, X: np.ndarray, y: np.ndarray, train: np.ndarray, test: np.ndarray) -> list[dict]:
    """Fit one candidate on one fold; one result row per (variant, size)."""
    model = clone(candidate.estimator)
    start = time.perf_counter()
    model.fit(X[train], y[train])
    fit_s = time.perf_counter() - start
    rows = []

    def record(name: str, size: int | None, scores: np.ndarray, predict_s: float, fit_time: float, timing: str) -> None:
        threshold = 0.5 if hasattr(model, "predict_proba") else 0.0
        predicted = (scores >= threshold).astype(int)
        truth = y[test]
        rows.append(
            {
                "model": name,
                "size": size,
                "accuracy": accuracy_score(truth, predicted),
                "f1": f1_score(truth, predicted, zero_division=0),
                "precision": precision_score(truth, predicted, zero_division=0),
                "recall": recall_score(truth, predicted, zero_division=0),
                "roc_auc": roc_auc_score(truth, scores),
                "fit_s": fit_time,
                "fit_timing": timing,
                "predict_s": predict_s,
                "confusion": confusion_matrix(truth, predicted, labels=[0, 1]).tolist(),
                "scores": scores,
                "truth": truth,
            }
        )

    if not candidate.sizes:
        start = time.perf_counter()
        scores = _scores(model, X[test])
        record(candidate.name, None, scores, time.perf_counter() - start, fit_s, "measured")
        return rows
    top = max(candidate.sizes)
    if isinstance(model, AdaBoostClassifier):
        start = time.perf_counter()
        staged = list(model.staged_predict_proba(X[test]))
        staged_s = time.perf_counter() - start
        for size in candidate.sizes:
            index = min(size, len(staged)) - 1
            record(candidate.name, size, staged[index][:, 1], staged_s * size / top, fit_s * size / top, "pro-rated")
        return rows
    for size in candidate.sizes:
        if isinstance(model, WeightedRandomForestClassifier):
            for weighting in ("none", "accuracy", "thesis"):
                small = model.truncated(size, weighting)
                start = time.perf_counter()
                scores = small.predict_proba(X[test])[:, 1]
                name = f"{candidate.name} w={weighting}"
                record(name, size, scores, time.perf_counter() - start, fit_s * size / top, "pro-rated")
        else:
            start = time.perf_counter()
            scores = _forest_prefix_scores(model, X[test], size)
            record(candidate.name, size, scores, time.perf_counter() - start, fit_s * size / top, "pro-rated")
    return rows


def density_metrics(n_rows: int, n_features: int, n_classes: int) -> dict[str, float]:
    """Oshiro et al.'s D1–D3 (see the module docstring)."""
    log_a = np.log(n_features)
    return {
        "D1": round(float(np.log(n_rows) / log_a), 4),
        "D2": round(float(np.log(n_rows / n_classes) / log_a), 4),
        "D3": round(float(np.log((n_rows + 1) / (n_classes + 1)) / log_a), 4),
    }


def summarise(fold_rows: list[dict]) -> list[dict]:
    """Mean over folds per (model, size), with ē, c and Z for each β."""
    keys = sorted({(r["model"], r["size"] or 0) for r in fold_rows}, key=lambda k: (k[0], k[1]))
    table = []
    for model, size in keys:
        rows = [r for r in fold_rows if r["model"] == model and (r["size"] or 0) == size]
        entry: dict[str, Any] = {"model": model, "size": size or None}
        for k in ("accuracy", "f1", "precision", "recall", "roc_auc", "fit_s", "predict_s"):
            entry[k] = float(np.mean([r[k] for r in rows]))
        entry["cv_score"] = entry["accuracy"]  # accuracy on held-out folds *is* the CV score here
        entry["cv_score_std"] = float(np.std([r["accuracy"] for r in rows]))
        entry["fit_timing"] = rows[0]["fit_timing"]
        entry["confusion"] = np.sum([r["confusion"] for r in rows], axis=0).tolist()
        entry["mean_estimate"] = float(np.mean([entry[k] for k in ESTIMATES]))
        table.append(entry)
    fastest = min(e["fit_s"] + e["predict_s"] for e in table)
    for entry in table:
        entry["c"] = fastest / (entry["fit_s"] + entry["predict_s"])
        for beta in BETAS:
            entry[f"Z_beta{beta}"] = entry["mean_estimate"] + beta * entry["c"]
    return table


def _label(entry: dict) -> str:
    return entry["model"] + (f" ×{entry['size']}" if entry["size"] else "")


def write_report(table: list[dict], fold_rows: list[dict], meta: dict, out: Path) -> None:
    """CSV, Markdown and JSON tables plus confusion-matrix, ROC and Z-vs-β plots."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    columns = ["model", "size", *ESTIMATES, "cv_score_std", "mean_estimate", "fit_s", "fit_timing", "predict_s", "c"]
    lines = [",".join(columns)]
    lines += [",".join(str(round(e[c], 4)) if isinstance(e[c], float) else str(e[c]) for c in columns) for e in table]
    (out / "results.csv").write_text("\n".join(lines) + "\n")
    best = max(table, key=lambda e: e["mean_estimate"])
    md = [
        "# Model selection",
        "",
        f"{meta['rows']} training rows ({meta['graspable']} graspable) from {meta['images']} images, "
        f"{meta['features']} features; {meta['folds']}-fold CV grouped by image, test on un-mirrored rows. "
        f"Density: D1 = {meta['density']['D1']}, D2 = {meta['density']['D2']}, D3 = {meta['density']['D3']}. "
        f"Study time {meta['seconds']:.0f} s.",
        "",
        "| model | size | CV | accuracy | F1 | precision | recall | ROC AUC | ē | fit s | predict s | best Z (β) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for e in sorted(table, key=lambda e: -e["mean_estimate"]):
        z, beta = max((e[f"Z_beta{b}"], b) for b in BETAS)
        md.append(
            f"| {e['model']} | {e['size'] or ''} | {e['cv_score']:.3f} | {e['accuracy']:.3f} | {e['f1']:.3f} | "
            f"{e['precision']:.3f} | {e['recall']:.3f} | {e['roc_auc']:.3f} | {e['mean_estimate']:.3f} | "
            f"{e['fit_s']:.2f}{'*' if e['fit_timing'] == 'pro-rated' else ''} | {e['predict_s']:.3f} | "
            f"{z:.2f} ({beta}) |"
        )
    md += [
        "",
        "\\* pro-rated from one fit of the largest ensemble (see the module docstring).",
        "",
        f"Best mean estimate: {_label(best)} (ē = {best['mean_estimate']:.3f}).",
    ]
    (out / "results.md").write_text("\n".join(md) + "\n")
    (out / "results.json").write_text(json.dumps({"meta": meta, "table": table}, indent=2))

    families = {}
    for e in table:
        family = e["model"]
        if family not in families or e["mean_estimate"] > families[family]["mean_estimate"]:
            families[family] = e
    chosen = sorted(families.values(), key=lambda e: -e["mean_estimate"])
    cols = 4
    rows_n = int(np.ceil(len(chosen) / cols))
    fig, axes = plt.subplots(rows_n, cols, figsize=(3.2 * cols, 3.0 * rows_n), squeeze=False)
    for ax, e in zip(axes.ravel(), chosen, strict=False):
        matrix = np.array(e["confusion"])
        ax.imshow(matrix, cmap="Blues")
        for (i, j), v in np.ndenumerate(matrix):
            ax.text(j, i, str(v), ha="center", va="center", fontsize=9)
        ax.set_title(_label(e), fontsize=8)
        ax.set_xticks([0, 1], ["pred 0", "pred 1"], fontsize=7)
        ax.set_yticks([0, 1], ["true 0", "true 1"], fontsize=7)
    for ax in axes.ravel()[len(chosen) :]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(out / "confusion_matrices.png", dpi=80)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 6))
    for e in chosen:
        rows = [r for r in fold_rows if r["model"] == e["model"] and r["size"] == e["size"]]
        fpr, tpr, _ = roc_curve(np.concatenate([r["truth"] for r in rows]), np.concatenate([r["scores"] for r in rows]))
        ax.plot(fpr, tpr, label=f"{_label(e)} (AUC {e['roc_auc']:.3f})", linewidth=1)
    ax.plot([0, 1], [0, 1], "k:", linewidth=0.8)
    ax.set_xlabel("false positive rate")
    ax.set_ylabel("true positive rate")
    ax.legend(fontsize=6, loc="lower right")
    fig.tight_layout()
    fig.savefig(out / "roc_curves.png", dpi=90)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 5))
    for e in chosen:
        ax.plot(BETAS, [e[f"Z_beta{b}"] for b in BETAS], marker="o", markersize=3, label=_label(e), linewidth=1)
    ax.set_xlabel("β (weight of the speed term c = t_min / t)")
    ax.set_ylabel("Z = ē + β·c")
    ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(out / "z_vs_beta.png", dpi=90)
    plt.close(fig)


def run_study(rows: LabelledFeatures, *, quick: bool, folds: int, seed: int, n_jobs: int) -> tuple[list, list]:
    """All (candidate, fold) fits in parallel; returns the summary table and the per-fold rows."""
    X, y = rows.features, rows.labels
    splits = [(train, test[~rows.mirrored[test]]) for train, test in GroupKFold(folds).split(X, y, rows.sample_ids)]
    tasks = [(c, train, test) for c in candidates(quick, seed) for train, test in splits]
    # Longest tasks first, so the pool does not end waiting on one big forest.
    tasks.sort(key=lambda t: -(max(t[0].sizes) if t[0].sizes else 1))
    results = Parallel(n_jobs=n_jobs, verbose=0)(delayed(_run_fold)(c, X, y, tr, te) for c, tr, te in tasks)
    fold_rows = [row for result in results for row in result]
    return summarise(fold_rows), fold_rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m app.training.select", description="Model-selection study.")
    parser.add_argument("--dataset", type=Path, required=True)
    parser.add_argument("--out", type=Path, default=Path("reports/selection"))
    parser.add_argument("--quick", action="store_true", help="a small grid on a few images (for CI)")
    parser.add_argument("--folds", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-jobs", type=int, default=-1)
    args = parser.parse_args(argv)
    start = time.perf_counter()
    try:
        samples = list(open_dataset(args.dataset))
    except GraspError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if args.quick:
        samples = samples[:: max(1, len(samples) // 12)][:12]
    rows = training_rows(samples, seed=args.seed, progress=not args.quick)
    folds = min(args.folds, len(set(rows.sample_ids)))
    table, fold_rows = run_study(rows, quick=args.quick, folds=folds, seed=args.seed, n_jobs=args.n_jobs)
    meta = {
        "dataset": str(args.dataset),
        "images": len(samples),
        "rows": len(rows.labels),
        "graspable": int(rows.labels.sum()),
        "features": int(rows.features.shape[1]),
        "folds": folds,
        "quick": args.quick,
        "density": density_metrics(len(rows.labels), rows.features.shape[1], 2),
        "seconds": time.perf_counter() - start,
    }
    write_report(table, fold_rows, meta, args.out)
    print((args.out / "results.md").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
