"""Detection accuracy: a stored model on a dataset, or the whole recipe under grouped k-fold CV.

    python -m app.training.evaluate --dataset PATH --model latest|VERSION [--store DIR] [--name NAME]
    python -m app.training.evaluate --dataset PATH --folds 5 [--split image|object] [--config FILE]
                                    [--first-step-weight W]

Per image: is the best grasp right under the rectangle metric (30° / IoU 0.25) and the thesis's (20° / 0.30), under
the point metric (centre within 20 px of a labelled positive's), is some top-k grasp right, and does some first-step
candidate already match (the search's **recall@K**, which bounds the rest) — plus the detection latency. With
``--folds`` each fold's model is trained (the full recipe, search rounds included) on the other folds' images only.
Writes ``summary.json``, ``images.csv``, ``summary.md`` and PNG overlays of the failures (prediction blue, labelled
positives green) under ``--out``.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np
from sklearn.model_selection import GroupKFold

from app.core.detector import DetectorConfig, GraspDetector
from app.core.metrics import CORNELL_METRIC, THESIS_METRIC, PointMetric
from app.core.rectangles import corners_many, rectangles_to_array
from app.core.search import SearchConfig
from app.datasets.opening import open_dataset
from app.datasets.sample import GraspSample
from app.errors import GraspError, NoObjectFound
from app.store import ModelStore
from app.training.train import TrainingConfig, train_model

logger = logging.getLogger("app.training.evaluate")
POINT_METRIC = PointMetric(20.0)


def evaluate_image(detector: GraspDetector, sample: GraspSample, top_k: int) -> dict:
    """One image's outcome (see the module docstring)."""
    truths = rectangles_to_array(sample.positives)
    row: dict = {"sample_id": sample.sample_id, "object_id": sample.object_id or ""}
    start = time.perf_counter()
    try:
        detection, candidates = detector.detect_with_candidates(sample.frame, top_k=top_k)
    except NoObjectFound as error:
        row.update(found=False, error=str(error), correct=False, correct_thesis=False, correct_point=False)
        row.update(correct_top_k=False, recall_at_k=False, latency_ms=(time.perf_counter() - start) * 1e3)
        return row
    row["latency_ms"] = detection.timings_ms["total"]
    best = detection.best.rectangle
    grasp_params = np.array([g.rectangle.as_array() for g in detection.grasps])
    row.update(
        found=True,
        correct=bool(CORNELL_METRIC.match_matrix(best.as_array(), truths).any()),
        correct_thesis=bool(THESIS_METRIC.match_matrix(best.as_array(), truths).any()),
        correct_point=POINT_METRIC.matches_any(best, list(sample.positives)),
        correct_top_k=bool(CORNELL_METRIC.match_matrix(grasp_params, truths).any()),
        recall_at_k=bool(CORNELL_METRIC.match_matrix(candidates.params, truths).any()),
        probability=detection.best.probability,
        best=best.as_array().round(2).tolist(),
        timings_ms=detection.timings_ms,
    )
    return row


def _overlay(sample: GraspSample, row: dict, path: Path) -> None:
    image = sample.frame.rgb[..., ::-1].copy()
    for corners in corners_many(rectangles_to_array(sample.positives)):
        cv2.polylines(image, [np.rint(corners).astype(np.int32)], True, (0, 200, 0), 1, cv2.LINE_AA)
    if row.get("best") is not None:
        cv2.polylines(image, [np.rint(corners_many(row["best"])[0]).astype(np.int32)], True, (255, 0, 0), 2)
    cv2.imwrite(str(path), image)


def summarise(rows: list[dict]) -> dict:
    """Rates over images, latency, and the per-object table."""
    n = len(rows)
    rate = {k: round(sum(r[k] for r in rows) / n, 4) for k in ("correct", "correct_thesis", "correct_point")}
    rate.update({k: round(sum(r[k] for r in rows) / n, 4) for k in ("correct_top_k", "recall_at_k", "found")})
    latencies = [r["latency_ms"] for r in rows if r.get("found")]
    per_object: dict[str, list[bool]] = defaultdict(list)
    for r in rows:
        per_object[r["object_id"] or "?"].append(r["correct"])
    return {
        "images": n,
        "rates": rate,
        "latency_ms": {
            "median": round(float(np.median(latencies)), 2),
            "p90": round(float(np.percentile(latencies, 90)), 2),
        }
        if latencies
        else None,
        "per_object": {
            k: {"images": len(v), "correct": round(float(np.mean(v)), 3)} for k, v in sorted(per_object.items())
        },
    }


def _markdown(summary: dict, meta: dict) -> str:
    r = summary["rates"]
    lines = [
        f"# Detection — {meta['mode']}, search every {meta['angle_step_deg']:g}°",
        "",
        f"{summary['images']} images of {meta['dataset']}; model: {meta['model']}; first-step weight in the ranking "
        f"{meta['first_step_weight']:g}.",
        "",
        "| metric | value |",
        "|---|---:|",
        f"| top-1, rectangle metric (30°, IoU 0.25) | {r['correct']:.3f} |",
        f"| top-1, thesis metric (20°, IoU 0.30) | {r['correct_thesis']:.3f} |",
        f"| top-1, point metric (20 px) | {r['correct_point']:.3f} |",
        f"| top-{meta['top_k']}, rectangle metric | {r['correct_top_k']:.3f} |",
        f"| first-step recall@{meta['candidates']} | {r['recall_at_k']:.3f} |",
        f"| object found | {r['found']:.3f} |",
    ]
    if summary["latency_ms"]:
        latency = summary["latency_ms"]
        lines.append(f"| detection latency, median / p90 (ms) | {latency['median']} / {latency['p90']} |")
    lines += ["", "| object | images | top-1 correct |", "|---|---:|---:|"]
    lines += [f"| {k} | {v['images']} | {v['correct']:.2f} |" for k, v in summary["per_object"].items()]
    return "\n".join(lines) + "\n"


def cross_validated_rows(
    samples: list[GraspSample],
    config: TrainingConfig,
    folds: int,
    split: str,
    detector_configs: dict[float, DetectorConfig],
    top_k: int,
) -> dict[float, list[dict]]:
    """Train on k−1 folds of images (grouped by image or object), detect on the held-out fold — with each of the
    detector configurations (one per search angle step), so they are compared on the same models."""
    if split == "object" and any(not s.object_id for s in samples):
        raise ValueError("object-wise folds need an object id for every image")
    groups = [s.sample_id if split == "image" else s.object_id for s in samples]
    rows: dict[float, list[dict]] = {step: [] for step in detector_configs}
    for fold, (train, test) in enumerate(GroupKFold(folds).split(samples, groups=groups)):
        start = time.perf_counter()
        model, _ = train_model([samples[i] for i in train], config)
        logger.info("fold %d: trained on %d images in %.0f s", fold, len(train), time.perf_counter() - start)
        for step, detector_config in detector_configs.items():
            detector = GraspDetector(model, detector_config)
            rows[step] += [{**evaluate_image(detector, samples[i], top_k), "fold": fold} for i in test]
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m app.training.evaluate", description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, required=True)
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--model", help="a stored version to evaluate, or 'latest'")
    mode.add_argument("--folds", type=int, help="cross-validate the training recipe with this many folds")
    parser.add_argument("--split", choices=["image", "object"], default="image")
    parser.add_argument("--store", type=Path, default=Path("model_store"))
    parser.add_argument("--name", default="grasp-forest")
    parser.add_argument("--config", type=Path, help="training config for --folds (JSON or TOML)")
    parser.add_argument(
        "--angle-step",
        default=str(SearchConfig().angle_step_deg),
        help="search angle step in degrees, or a comma list to compare (each gets its own report folder)",
    )
    parser.add_argument(
        "--first-step-weight",
        type=float,
        default=DetectorConfig().first_step_weight,
        help="weight of the first step's probability in the ranking (0: the forest alone, as the thesis ranks)",
    )
    parser.add_argument("--top-k", type=int, default=5)
    parser.add_argument("--out", type=Path, default=Path("reports/eval"))
    parser.add_argument("--overlays", type=int, default=12, help="failure overlays to write (0: none)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    try:
        steps = [float(v) for v in args.angle_step.split(",")]
        configs = {
            step: DetectorConfig(search=SearchConfig(angle_step_deg=step), first_step_weight=args.first_step_weight)
            for step in steps
        }
        samples = [s for s in open_dataset(args.dataset) if s.positives]
        if args.model is not None:
            stored = ModelStore(args.store).load(args.name, args.model)
            by_step = {}
            for step, detector_config in configs.items():
                detector = GraspDetector(stored.model, detector_config)
                by_step[step] = [evaluate_image(detector, s, args.top_k) for s in samples]
            meta_model, mode = f"{stored.name} {stored.version}", "stored model"
        else:
            config = TrainingConfig.from_file(args.config)
            by_step = cross_validated_rows(samples, config, args.folds, args.split, configs, args.top_k)
            meta_model, mode = f"trained per fold ({config.feature_set})", f"{args.folds}-fold {args.split}-wise CV"
    except (GraspError, ValueError, OSError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    for step, rows in by_step.items():
        out = args.out if len(by_step) == 1 else args.out / f"angle_step_{step:g}"
        _write(rows, samples, out, {"dataset": str(args.dataset), "model": meta_model, "mode": mode}, step, args)
    return 0


def _write(rows: list[dict], samples: list[GraspSample], out: Path, meta: dict, step: float, args) -> None:
    summary = summarise(rows)
    meta = {**meta, "angle_step_deg": step, "first_step_weight": args.first_step_weight, "top_k": args.top_k}
    meta["candidates"] = SearchConfig().top_k
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps({"meta": meta, **summary}, indent=2))
    (out / "summary.md").write_text(_markdown(summary, meta))
    keys = ["sample_id", "object_id", "fold", "found", "correct", "correct_thesis", "correct_point", "correct_top_k"]
    keys += ["recall_at_k", "latency_ms"]
    lines = [",".join(keys)] + [",".join(str(r.get(k, "")) for k in keys) for r in rows]
    (out / "images.csv").write_text("\n".join(lines) + "\n")
    by_id = {s.sample_id: s for s in samples}
    for row in [r for r in rows if not r["correct"]][: args.overlays]:
        _overlay(by_id[row["sample_id"]], row, out / f"failure_{row['sample_id']}.png")
    print(_markdown(summary, meta))


if __name__ == "__main__":
    raise SystemExit(main())
