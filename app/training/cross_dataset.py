"""The cross-dataset table: how the recipe carries from one dataset, camera and scale to another.

    python -m app.training.cross_dataset --cornell PATH --jacquard PATH [--jacquard PATH …] [--folds 5]
                                         [--config FILE] [--out reports/cross_dataset]

On the development images only (the locked-away objects of :mod:`app.training.lockbox` stay out), four runs:

1. **Cornell → Jacquard**: one model trained on every Cornell image, tested on every Jacquard view;
2. **Jacquard → Cornell**: the other way round;
3. **Cornell only, object-wise CV**: ``--folds`` folds of whole Cornell objects (the Cornell-only model's figure);
4. **both, object-wise CV**: folds that hold whole objects of each dataset out at once
   (:func:`app.training.samples.fold_of_samples`), so Jacquard's four development objects are left out one at a
   time; reported per dataset.

Each run writes its own report folder (per-image CSV, failure overlays, reliability diagram) under ``--out``, and
the table goes to ``summary.md`` and ``summary.json`` there.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

from app.errors import GraspError
from app.training.allocator import keep_freed_memory
from app.training.detection_cv import cross_validated_rows, train_and_test
from app.training.outcomes import write_reports
from app.training.reliability import plot_reliability
from app.training.samples import load_samples
from app.training.train import TrainingConfig

logger = logging.getLogger("app.training.cross_dataset")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m app.training.cross_dataset", description=__doc__.splitlines()[0])
    parser.add_argument("--cornell", type=Path, action="append", required=True, help="Cornell folder (repeatable)")
    parser.add_argument("--jacquard", type=Path, action="append", required=True, help="Jacquard folder (repeatable)")
    parser.add_argument("--folds", type=int, default=5)
    parser.add_argument("--config", type=Path, help="training config (JSON or TOML)")
    parser.add_argument("--top-k", type=int, default=5)
    parser.add_argument("--out", type=Path, default=Path("reports/cross_dataset"))
    return parser


def _record(name: str, slug: str, rows: list[dict], samples: list, out: Path, meta: dict, seconds: float) -> dict:
    tested = sorted({s.dataset for s in samples})
    summary = write_reports(rows, samples, out / slug, {**meta, "mode": name, "datasets": tested})
    calibration = summary["calibration"]["best_grasp"]
    if calibration:
        plot_reliability(calibration, str(out / slug / "reliability.png"), name)
    per_dataset = {k: v["rates"]["correct"] for k, v in summary["per_dataset"].items()}
    counts = {k: f"{v['correct_images']}/{v['images']}" for k, v in summary["per_dataset"].items()}
    logger.info("%s: %s (%.0f s)", name, counts, seconds)
    return {
        "run": name,
        "folder": slug,
        "top1": per_dataset,
        "counts": counts,
        "ece_best_grasp": None if calibration is None else calibration["ece"],
        "ece_best_grasp_95ci_objects": None if calibration is None else calibration.get("ece_95ci_objects"),
        "seconds": round(seconds, 1),
    }


def _markdown(results: list[dict], meta: dict) -> str:
    lines = [
        "# Cross-dataset detection (development images only)",
        "",
        f"Model: {meta['model']}; top-1 under the rectangle metric (30°, IoU 0.25); {meta['folds']}-fold object-wise "
        "CV where the run says CV.",
        "",
        "| run | Cornell | Jacquard | ECE (best grasp; bootstrap 2.5–97.5 %, objects resampled) |",
        "|---|---:|---:|---:|",
    ]
    for r in results:
        cells = [f"{r['top1'][d]:.3f} ({r['counts'][d]})" if d in r["top1"] else "—" for d in ("cornell", "jacquard")]
        ece = "—" if r["ece_best_grasp"] is None else f"{r['ece_best_grasp']:.3f}"
        interval = r.get("ece_best_grasp_95ci_objects")
        ece += "" if interval is None else f" ({interval[0]:.3f}–{interval[1]:.3f})"
        lines.append(f"| {r['run']} | {cells[0]} | {cells[1]} | {ece} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    try:
        config = TrainingConfig.from_file(args.config)
        cornell = load_samples(args.cornell)
        jacquard = load_samples(args.jacquard)
    except (GraspError, ValueError, OSError, TypeError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    meta = {"datasets": [str(p) for p in args.cornell + args.jacquard], "model": config.feature_set}
    meta.update(detector="the model's own ranking and scale", top_k=args.top_k, folds=args.folds)
    runs = [
        (
            "Cornell → Jacquard",
            "cornell_to_jacquard",
            lambda: train_and_test(cornell, jacquard, config, top_k=args.top_k),
            jacquard,
        ),
        (
            "Jacquard → Cornell",
            "jacquard_to_cornell",
            lambda: train_and_test(jacquard, cornell, config, top_k=args.top_k),
            cornell,
        ),
        (
            "Cornell only, object-wise CV",
            "cornell_cv",
            lambda: cross_validated_rows(cornell, config, args.folds, "object", top_k=args.top_k),
            cornell,
        ),
        (
            "both, object-wise CV",
            "both_cv",
            lambda: cross_validated_rows(cornell + jacquard, config, args.folds, "object", top_k=args.top_k),
            cornell + jacquard,
        ),
    ]
    results = []
    for name, slug, run, tested in runs:
        start = time.perf_counter()
        rows = run()
        results.append(_record(name, slug, rows, tested, args.out, meta, time.perf_counter() - start))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "summary.json").write_text(json.dumps({"meta": meta, "runs": results}, indent=2))
    text = _markdown(results, meta)
    (args.out / "summary.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    keep_freed_memory()  # it trains models: as the training job does (app.training.allocator)
    raise SystemExit(main())
