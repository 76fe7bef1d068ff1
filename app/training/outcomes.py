"""Per-image detection outcomes, their summary, and the report files an evaluation writes.

Per image: is the best grasp right under the rectangle metric (30° / IoU 0.25) and the thesis's (20° / 0.30), under
the point metric (centre within 20 px of a labelled positive's), is some top-k grasp right, and does some first-step
candidate already match (the search's **recall@K**, which bounds the rest) — plus the detection latency, and each
returned grasp's probability beside whether it is right (the data of the reliability diagram).
"""

from __future__ import annotations

import json
import re
import time
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np

from app.core.detector import GraspDetector
from app.core.metrics import CORNELL_METRIC, THESIS_METRIC, PointMetric
from app.core.rectangles import corners_many, rectangles_to_array
from app.datasets.sample import GraspSample
from app.errors import NoObjectFound
from app.training.reliability import ece_interval, reliability

POINT_METRIC = PointMetric(20.0)
CSV_KEYS = (
    "sample_id",
    "object_id",
    "dataset",
    "fold",
    "test_scale",
    "found",
    "correct",
    "correct_thesis",
    "correct_point",
    "correct_top_k",
    "recall_at_k",
    "probability",
    "latency_ms",
)


def evaluate_image(detector: GraspDetector, sample: GraspSample, top_k: int) -> dict:
    """One image's outcome (see the module docstring)."""
    truths = rectangles_to_array(sample.positives)
    row: dict = {"sample_id": sample.sample_id, "object_id": sample.object_id or "", "dataset": sample.dataset}
    start = time.perf_counter()
    try:
        detection, candidates = detector.detect_with_candidates(sample.frame, top_k=top_k)
    except NoObjectFound as error:
        row.update(found=False, error=str(error), correct=False, correct_thesis=False, correct_point=False)
        row.update(correct_top_k=False, recall_at_k=False, latency_ms=(time.perf_counter() - start) * 1e3)
        row.update(probability=None, grasps=[])
        return row
    row["latency_ms"] = detection.timings_ms["total"]
    best = detection.best.rectangle
    grasp_params = np.array([g.rectangle.as_array() for g in detection.grasps])
    grasp_correct = CORNELL_METRIC.match_matrix(grasp_params, truths).any(axis=1)
    row.update(
        found=True,
        correct=bool(grasp_correct[0]),
        correct_thesis=bool(THESIS_METRIC.match_matrix(best.as_array(), truths).any()),
        correct_point=POINT_METRIC.matches_any(best, list(sample.positives)),
        correct_top_k=bool(grasp_correct.any()),
        recall_at_k=bool(CORNELL_METRIC.match_matrix(candidates.params, truths).any()),
        probability=round(detection.best.probability, 4),
        best=best.as_array().round(2).tolist(),
        grasps=[[round(g.probability, 4), bool(c)] for g, c in zip(detection.grasps, grasp_correct, strict=True)],
        timings_ms=detection.timings_ms,
    )
    return row


def _rates(rows: list[dict]) -> dict[str, float]:
    keys = ("correct", "correct_thesis", "correct_point", "correct_top_k", "recall_at_k", "found")
    return {k: round(sum(bool(r[k]) for r in rows) / len(rows), 4) for k in keys}


def _best_grasp_ece(rows: list[dict]) -> float | None:
    found = [r for r in rows if r.get("found")]
    return reliability([r["probability"] for r in found], [r["correct"] for r in found])["ece"] if found else None


def best_grasp_ece_interval(rows: list[dict]) -> tuple[float, float] | None:
    """The best grasps' ECE's bootstrap spread, whole objects resampled (:func:`.reliability.ece_interval`)."""
    found = [r for r in rows if r.get("found")]
    if not found:
        return None
    groups = [str(r.get("object_id") or r.get("sample_id")) for r in found]
    return ece_interval([r["probability"] for r in found], [r["correct"] for r in found], groups)


def summarise(rows: list[dict]) -> dict:
    """Rates over images (overall and per dataset), latency, calibration, and the per-object table."""
    latencies = [r["latency_ms"] for r in rows if r.get("found")]
    per_object: dict[str, list[bool]] = defaultdict(list)
    per_dataset: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        per_object[r["object_id"] or "?"].append(r["correct"])
        per_dataset[r.get("dataset") or "?"].append(r)
    best = [(r["probability"], r["correct"]) for r in rows if r.get("found")]
    returned = [tuple(g) for r in rows for g in r.get("grasps", [])]
    return {
        "images": len(rows),
        "correct_images": sum(bool(r["correct"]) for r in rows),
        "rates": _rates(rows),
        "per_dataset": {
            k: {
                "images": len(v),
                "correct_images": sum(bool(r["correct"]) for r in v),
                "rates": _rates(v),
                "best_grasp_ece": _best_grasp_ece(v),
                "best_grasp_ece_95ci_objects": best_grasp_ece_interval(v),
            }
            for k, v in sorted(per_dataset.items())
        },
        "latency_ms": {
            "median": round(float(np.median(latencies)), 2),
            "p90": round(float(np.percentile(latencies, 90)), 2),
        }
        if latencies
        else None,
        "calibration": {
            "best_grasp": {
                **reliability([p for p, _ in best], [c for _, c in best]),
                "ece_95ci_objects": best_grasp_ece_interval(rows),
            }
            if best
            else None,
            "returned_grasps": reliability([p for p, _ in returned], [c for _, c in returned]) if returned else None,
        },
        "per_object": {
            k: {"images": len(v), "correct": round(float(np.mean(v)), 3)} for k, v in sorted(per_object.items())
        },
    }


def markdown(summary: dict, meta: dict) -> str:
    """The summary as a Markdown report."""
    r = summary["rates"]
    lines = [
        f"# Detection — {meta['mode']}",
        "",
        f"{summary['images']} images of {', '.join(meta['datasets'])}; model: {meta['model']}; {meta['detector']}.",
        "",
        "| metric | value |",
        "|---|---:|",
        f"| top-1, rectangle metric (30°, IoU 0.25) | {r['correct']:.3f} ({summary['correct_images']}"
        f"/{summary['images']}) |",
        f"| top-1, thesis metric (20°, IoU 0.30) | {r['correct_thesis']:.3f} |",
        f"| top-1, point metric (20 px) | {r['correct_point']:.3f} |",
        f"| top-{meta['top_k']}, rectangle metric | {r['correct_top_k']:.3f} |",
        f"| first-step recall (all candidates) | {r['recall_at_k']:.3f} |",
        f"| object found | {r['found']:.3f} |",
    ]
    if summary["latency_ms"]:
        latency = summary["latency_ms"]
        lines.append(f"| detection latency, median / p90 (ms) | {latency['median']} / {latency['p90']} |")
    for name, calibration in summary["calibration"].items():
        if calibration:
            interval = calibration.get("ece_95ci_objects")
            within = "" if interval is None else f" (bootstrap over objects {interval[0]:.3f}–{interval[1]:.3f})"
            lines.append(
                f"| calibration of the {name.replace('_', ' ')}: ECE ({calibration['count']} grasps) "
                f"| {calibration['ece']:.3f}{within} |"
            )
    if len(summary["per_dataset"]) > 1:
        lines += ["", "| dataset | images | top-1 correct | ECE, best grasp |", "|---|---:|---:|---:|"]
        lines += [
            f"| {k} | {v['images']} | {v['rates']['correct']:.3f} ({v['correct_images']}/{v['images']}) "
            f"| {'—' if v.get('best_grasp_ece') is None else format(v['best_grasp_ece'], '.3f')} |"
            for k, v in summary["per_dataset"].items()
        ]
    lines += ["", "| object | images | top-1 correct |", "|---|---:|---:|"]
    lines += [f"| {k} | {v['images']} | {v['correct']:.2f} |" for k, v in summary["per_object"].items()]
    return "\n".join(lines) + "\n"


def _safe_name(sample_id: str) -> str:
    """A file-name form of a sample id (Jacquard's hold a ``/``)."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", sample_id)


def write_overlay(sample: GraspSample, row: dict, path: Path) -> None:
    """The frame with its labelled positives (green) and the predicted best grasp (blue, thick)."""
    image = sample.frame.rgb[..., ::-1].copy()
    for corners in corners_many(rectangles_to_array(sample.positives)):
        cv2.polylines(image, [np.rint(corners).astype(np.int32)], True, (0, 200, 0), 1, cv2.LINE_AA)
    if row.get("best") is not None:
        cv2.polylines(image, [np.rint(corners_many(row["best"])[0]).astype(np.int32)], True, (255, 0, 0), 2)
    if not cv2.imwrite(str(path), image):
        raise OSError(f"could not write {path}")


def write_reports(
    rows: list[dict], samples: list[GraspSample], out: Path, meta: dict, *, overlays: int | None = None
) -> dict:
    """``summary.json``, ``summary.md``, ``images.csv`` and a failure overlay per miss (``overlays``: at most that
    many; ``None``: every miss) under ``out``; returns the summary."""
    summary = summarise(rows)
    out.mkdir(parents=True, exist_ok=True)
    for stale in out.glob("failure_*.png"):
        stale.unlink()
    (out / "summary.json").write_text(json.dumps({"meta": meta, **summary}, indent=2))
    (out / "summary.md").write_text(markdown(summary, meta))
    lines = [",".join(CSV_KEYS)] + [",".join(str(r.get(k, "")) for k in CSV_KEYS) for r in rows]
    (out / "images.csv").write_text("\n".join(lines) + "\n")
    by_id = {s.sample_id: s for s in samples}
    misses = [r for r in rows if not r["correct"]]
    for row in misses if overlays is None else misses[:overlays]:
        write_overlay(by_id[row["sample_id"]], row, out / f"failure_{_safe_name(row['sample_id'])}.png")
    return summary
