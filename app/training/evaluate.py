"""Detection accuracy: a stored model, the whole recipe under grouped k-fold CV, across datasets, or on the lockbox.

    python -m app.training.evaluate --dataset PATH [--dataset PATH …] --folds 5 [--split object|image]
    python -m app.training.evaluate --dataset PATH … --train-dataset PATH …     # train there, test here
    python -m app.training.evaluate --dataset PATH … --lockbox                   # once, at the end
    python -m app.training.evaluate --dataset PATH … --model latest|VERSION [--store DIR] [--name NAME]

Every mode but ``--lockbox`` works on the development images only: the objects of :mod:`app.training.lockbox`
are left out of training and testing alike. ``--lockbox`` trains on every development image of the datasets and
tests on their locked objects. With ``--folds`` each fold's model is trained (the full recipe, search rounds and
nested choices included) on the other folds' images only; ``object`` folds (the default, the headline figure) hold
whole objects out, in every dataset at once. Writes ``summary.json``, ``summary.md``, ``images.csv``, a failure
overlay per miss (prediction blue, labelled positives green) and a reliability diagram under ``--out``.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from app.core.detector import DetectorConfig, GraspDetector
from app.core.search import SearchConfig
from app.errors import GraspError
from app.store import ModelStore
from app.training.allocator import keep_freed_memory
from app.training.detection_cv import cross_validated_rows, rescaled, train_and_test
from app.training.outcomes import evaluate_image, markdown, write_reports
from app.training.reliability import plot_reliability
from app.training.samples import load_samples
from app.training.train import TrainingConfig

logger = logging.getLogger("app.training.evaluate")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m app.training.evaluate", description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, action="append", required=True, help="test data (repeatable)")
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--model", help="a stored version to evaluate, or 'latest'")
    mode.add_argument("--folds", type=int, help="cross-validate the training recipe with this many folds")
    mode.add_argument("--train-dataset", type=Path, action="append", help="train on these folders, test on --dataset")
    mode.add_argument("--lockbox", action="store_true", help="train on the development images, test on the locked")
    parser.add_argument("--split", choices=["image", "object"], default="object")
    parser.add_argument("--store", type=Path, default=Path("model_store"))
    parser.add_argument("--name", default="grasp-forest")
    parser.add_argument("--config", type=Path, help="training config (JSON or TOML) for the modes that train")
    parser.add_argument("--angle-step", type=float, default=SearchConfig().angle_step_deg, help="search step, degrees")
    parser.add_argument(
        "--plain-search",
        action="store_true",
        help="the first step's plain top candidates, without the per-opening quota (the thesis's search)",
    )
    parser.add_argument(
        "--first-step-weight",
        type=float,
        help="weight of the first step's probability in the ranking (0: the forest alone, as the thesis ranks); "
        "default: the model's own, chosen in training",
    )
    parser.add_argument("--top-k", type=int, default=5)
    parser.add_argument(
        "--test-scales",
        default="1",
        help="comma list of factors to resize the test frames by (a closer or finer camera), each its own report",
    )
    parser.add_argument("--out", type=Path, default=Path("reports/eval"))
    parser.add_argument("--overlays", type=int, help="failure overlays to write (default: one per miss)")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    detector_config = DetectorConfig(
        search=SearchConfig(angle_step_deg=args.angle_step, per_opening=not args.plain_search),
        first_step_weight=args.first_step_weight,
    )

    def detector(model) -> GraspDetector:
        return GraspDetector(model, detector_config)

    try:
        scales = [float(v) for v in args.test_scales.split(",")]
        test = load_samples(args.dataset, locked="only" if args.lockbox else "exclude")
        if not test:
            raise GraspError(f"no labelled test image in {', '.join(map(str, args.dataset))}")
        if args.model is not None:
            stored = ModelStore(args.store).load(args.name, args.model)
            run = detector(stored.model)
            rows = [
                {**evaluate_image(run, rescaled(s, scale), args.top_k), "fold": "", "test_scale": scale}
                for scale in scales
                for s in test
                if not s.synthetic  # a synthetic frame never counts in a real figure
            ]
            model_text, mode = f"{stored.name} {stored.version}", "stored model"
        else:
            config = TrainingConfig.from_file(args.config)
            model_text = f"trained per fold ({config.feature_set})"
            if args.folds is not None:
                rows = cross_validated_rows(
                    test, config, args.folds, args.split, detector=detector, top_k=args.top_k, test_scales=scales
                )
                mode = f"{args.folds}-fold {args.split}-wise CV"
            else:
                train_paths = args.train_dataset or args.dataset
                train = load_samples(train_paths, locked="exclude")
                rows = train_and_test(train, test, config, detector=detector, top_k=args.top_k, test_scales=scales)
                trained_on = ", ".join(map(str, train_paths))
                mode = (
                    f"lockbox (trained on the development images of {trained_on})"
                    if args.lockbox
                    else (f"trained on {trained_on}")
                )
                model_text = f"one model ({config.feature_set})"
    except (GraspError, ValueError, OSError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    meta = {
        "datasets": [str(p) for p in args.dataset],
        "model": model_text,
        "mode": mode,
        "detector": detector_config.describe(),
        "angle_step_deg": args.angle_step,
        "first_step_weight": args.first_step_weight,
        "top_k": args.top_k,
    }
    for scale in scales:
        out = args.out if len(scales) == 1 else args.out / f"test_scale_{scale:g}"
        scaled = [rescaled(s, scale) for s in test] if scale != 1.0 else test
        chosen = [r for r in rows if r["test_scale"] == scale]
        summary = write_reports(chosen, scaled, out, {**meta, "test_scale": scale}, overlays=args.overlays)
        calibration = summary["calibration"]["best_grasp"]
        if calibration:
            plot_reliability(calibration, str(out / "reliability.png"), f"best grasp per image — {mode}")
        print(markdown(summary, {**meta, "mode": f"{mode}, test frames × {scale:g}"}))
    return 0


if __name__ == "__main__":
    keep_freed_memory()  # it trains models: as the training job does (app.training.allocator)
    raise SystemExit(main())
