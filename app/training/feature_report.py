"""How well each feature group separates graspable from non-graspable rectangles (the thesis's figures 3-4…3-20
in numbers), with a few strip-histogram plots.

    python -m app.training.feature_report --dataset ../shared/data/cornell [--out reports/features]

For every group of :func:`app.core.features.registry.feature_groups`, a one-group logistic regression (standardised
features, L2, C = 0.1) is scored by ROC AUC under image-wise 5-fold cross-validation (``GroupKFold`` on the image,
so no image has rectangles on both sides of a split). Writes ``separability.json``, ``separability.md`` and PNG
plots of the mean strip histograms of positives and negatives.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from sklearn.linear_model import LogisticRegression
from sklearn.model_selection import GroupKFold, cross_val_score
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler

from app.core.features.registry import FEATURE_NAMES, feature_groups
from app.core.features.strips import STRIPS
from app.datasets.cornell import CornellDataset
from app.errors import DatasetError
from app.training.labelled_features import LabelledFeatures, labelled_features

#: Channels plotted by default: the depth cue, the edge parallel to the jaws, and the normal's angle.
PLOTTED_CHANNELS: tuple[str, ...] = ("cloud.depth", "img.edge.000", "cloud.normal")
REGULARISATION_C = 0.1


def group_auc(data: LabelledFeatures, columns: np.ndarray, n_folds: int = 5) -> tuple[float, float]:
    """Mean and standard deviation of the cross-validated ROC AUC of a logistic regression on ``columns``."""
    model = make_pipeline(StandardScaler(), LogisticRegression(C=REGULARISATION_C, max_iter=5000))
    scores = cross_val_score(
        model, data.features[:, columns], data.labels, groups=data.sample_ids, cv=GroupKFold(n_folds), scoring="roc_auc"
    )
    return float(scores.mean()), float(scores.std())


def separability(data: LabelledFeatures, n_folds: int = 5) -> dict[str, dict[str, float | int]]:
    """Per-group (and all-features) AUC table: ``{group: {"features": k, "auc": mean, "auc_std": std}}``."""
    groups = dict(feature_groups())
    groups["all"] = np.arange(len(FEATURE_NAMES))
    table: dict[str, dict[str, float | int]] = {}
    for group, columns in groups.items():
        mean, std = group_auc(data, columns, n_folds)
        table[group] = {"features": len(columns), "auc": round(mean, 4), "auc_std": round(std, 4)}
    return table


def mean_strip_histograms(data: LabelledFeatures, channel: str) -> dict[str, np.ndarray]:
    """Mean (3 strips, 15 bins) histogram of ``channel`` (e.g. ``cloud.depth``) for positives and negatives."""
    columns = [i for i, name in enumerate(FEATURE_NAMES) if name.startswith(f"{channel}.") and ".ratio." not in name]
    if len(columns) != 3 * 15:
        raise ValueError(f"{channel!r} is not a strip-histogram channel (found {len(columns)} columns)")
    block = data.features[:, columns].reshape(-1, 3, 15)
    return {"positive": block[data.labels == 1].mean(axis=0), "negative": block[data.labels == 0].mean(axis=0)}


def plot_channel(data: LabelledFeatures, channel: str, path: Path) -> None:
    """Bar plots of the mean strip histograms of one channel, positives against negatives."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    means = mean_strip_histograms(data, channel)
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.2), sharey=True)
    bins = np.arange(15)
    for k, (ax, strip) in enumerate(zip(axes, STRIPS, strict=True)):
        ax.bar(bins - 0.2, means["positive"][k], width=0.4, label="graspable (cpos)", color="tab:green")
        ax.bar(bins + 0.2, means["negative"][k], width=0.4, label="not graspable (cneg)", color="tab:red")
        ax.set_title(f"{channel} — {strip} strip")
        ax.set_xlabel("bin")
    axes[0].set_ylabel("mean share of the strip")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _markdown(table: dict[str, dict[str, float | int]], data: LabelledFeatures, dataset: str) -> str:
    lines = [
        f"# Feature separability — {dataset}",
        "",
        f"{int(data.labels.sum())} positive and {int((data.labels == 0).sum())} negative rectangles from "
        f"{len(set(data.sample_ids))} images; one-group logistic regression, ROC AUC, image-wise 5-fold CV.",
        "",
        "| group | features | ROC AUC | std |",
        "|---|---:|---:|---:|",
    ]
    lines += [f"| {g} | {r['features']} | {r['auc']:.3f} | {r['auc_std']:.3f} |" for g, r in table.items()]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Feature separability report (ROC AUC per feature group).")
    parser.add_argument("--dataset", type=Path, required=True, help="a Cornell-format folder")
    parser.add_argument("--out", type=Path, default=Path("reports/features"))
    parser.add_argument("--folds", type=int, default=5)
    args = parser.parse_args(argv)
    try:
        data = labelled_features(CornellDataset(args.dataset))
    except DatasetError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    table = separability(data, args.folds)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "separability.json").write_text(json.dumps({"dataset": str(args.dataset), "groups": table}, indent=2))
    (args.out / "separability.md").write_text(_markdown(table, data, str(args.dataset)))
    for channel in PLOTTED_CHANNELS:
        plot_channel(data, channel, args.out / f"hist_{channel.replace('.', '_')}.png")
    print(_markdown(table, data, str(args.dataset)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
