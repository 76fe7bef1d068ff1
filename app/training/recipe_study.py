"""Does weighting help, and does feature selection? The training recipe under grouped CV, varied one knob at a time.

    python -m app.training.recipe_study --dataset ../shared/data/cornell [--out reports/selection]

Runs :func:`app.training.cross_validation.cross_validate` (feature selection and fitting redone inside every fold)
for the tree weightings ``none`` / ``accuracy`` / ``thesis`` with the selected features, and for ``thesis``
weighting on all 2110 features; image-wise folds, and object-wise for the default recipe. Writes ``recipe.json``
and ``recipe.md``, with the selected-feature counts per group of a model fitted on all rows.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

from app.datasets.opening import open_dataset
from app.errors import GraspError
from app.training.cross_validation import cross_validate
from app.training.labelled_features import training_rows
from app.training.train import TrainingConfig, fit_model, selected_per_group


def variants(base: TrainingConfig) -> dict[str, tuple[TrainingConfig, str]]:
    """Named (config, split) pairs: the default recipe varied one knob at a time."""
    out = {}
    for weighting in ("none", "accuracy", "thesis"):
        forest = dataclasses.replace(base.forest, weighting=weighting)
        out[f"selected, w={weighting}"] = (dataclasses.replace(base, forest=forest), "image")
    out["all 2110, w=thesis"] = (dataclasses.replace(base, select_features=False), "image")
    out["selected, w=thesis, object-wise"] = (base, "object")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m app.training.recipe_study", description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, required=True)
    parser.add_argument("--out", type=Path, default=Path("reports/selection"))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    try:
        samples = list(open_dataset(args.dataset))
    except GraspError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    base = TrainingConfig(seed=args.seed, feature_set="thesis-v1")  # the thesis's features, as its study
    rows = training_rows(samples, seed=base.seed, feature_set_name=base.feature_set)
    results = {}
    for name, (config, split) in variants(base).items():
        start = time.perf_counter()
        try:
            report = cross_validate(rows, config, split)  # type: ignore[arg-type]
        except ValueError as error:  # e.g. object-wise folds without object ids
            results[name] = {"skipped": str(error)}
            continue
        results[name] = {**report["mean"], "split": split, "seconds": round(time.perf_counter() - start, 1)}
    groups = selected_per_group(fit_model(rows, base))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "recipe.json").write_text(json.dumps({"variants": results, "selected_per_group": groups}, indent=2))
    lines = [
        "# Training recipe under grouped 5-fold CV (per rectangle, un-mirrored test rows)",
        "",
        "| variant | folds | accuracy | ROC AUC | F1 | first-step AUC | features | fit s / fold | predict ms / row |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, r in results.items():
        if "skipped" in r:
            lines.append(f"| {name} | skipped: {r['skipped']} | | | | | | | |")
            continue
        lines.append(
            f"| {name} | {r['split']} | {r['accuracy']:.4f} ± {r['accuracy_std']:.4f} | {r['roc_auc']:.4f} | "
            f"{r['f1']:.3f} | {r['scorer_roc_auc']:.3f} | {r['selected_features']:.0f} | {r['fit_s']:.2f} | "
            f"{r['predict_ms_per_row']:.4f} |"
        )
    lines += ["", "Selected features per group (model fitted on all rows): "]
    lines += [", ".join(f"{g} {n}" for g, n in groups.items())]
    (args.out / "recipe.md").write_text("\n".join(lines) + "\n")
    print((args.out / "recipe.md").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
