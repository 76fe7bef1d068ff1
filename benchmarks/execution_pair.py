"""What a switch of the detector costs: one model, in-process, with it on and off, request for request.

Run with ``python -m benchmarks.execution_pair [--switch SWITCH] [--store DIR] [--runs N]`` (writes
``reports/bench_runs/execution_pair.json`` unless ``--out`` says otherwise); ``SWITCH`` is one of
``stage|finger_volume|edge_margin|unseen|across_offset|split_fallback|square_to_outline|answer_reranker|``
``piece_centres|piece_profiles``.
``stage`` (the default): the execution stage (:mod:`app.core.execution_ranking`; the store's active model must have
one); ``finger_volume``: the fingers' volumes checked in 3-D (:mod:`app.core.finger_volume`); ``edge_margin``: the
plates' edge margin (:mod:`app.core.plate_edge`); ``unseen``: the fingers' unseen share
(:mod:`app.core.unseen_volume`); ``across_offset``: the veto of grasps far from the object's middle (its fraction
is measured either way, with the edge margin); ``split_fallback``: touching objects split when every candidate is
vetoed (:mod:`app.core.detector`; it runs only on such frames); ``square_to_outline``: each executable candidate
squared to the object's outline (:mod:`app.core.squaring`; off by default, so "on" is the default configuration
with it on and "off" the default); ``answer_reranker``: the first answers re-ordered by the committed re-ranker
(:mod:`app.core.answer_ranking`, ``reports/studies/state_candidates/reranker.json``; off by default, likewise);
``piece_centres``: each candidate's centre offset measured from its piece of the blob (``DetectorConfig.piece_centres``:
the blob cut where its depth jumps, on every request with a gripper and metres; on by default); ``piece_profiles``:
each candidate's pad band sampled on its piece (``CheckConfig.piece_profiles``; off by default, likewise). Per
Cornell frame (with intrinsics, as a user
sending ``intrinsics=kinect_v1`` would) and the ``rethink_electric`` gripper, at the service's default ``top_k`` of
5, the two detectors alternate (which goes first flips every round), so both meet the same moments of a machine
whose speed drifts; the report gives each one's median and the median of the paired differences (on minus off).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from app.core.answer_ranking import AnswerRanker
from app.core.detector import DetectorConfig, GraspDetector
from app.core.grasp_checks import CheckConfig
from app.core.gripper import Gripper
from app.datasets.cornell import CornellDataset
from app.store import ModelStore
from benchmarks.serving import SHARED_DATA, samples
from benchmarks.timing import benchmark_parser, machine, write_report

#: The service's default number of grasps answered.
TOP_K = 5
#: Rounds left out at the start of each frame.
WARMUP = 3
#: Each switch's detector configuration when off (on: the default configuration, or :data:`ON` where it names one).
SWITCHES = {
    "stage": DetectorConfig(execution_ranking=False),
    "finger_volume": DetectorConfig(checks=CheckConfig(finger_volume=False)),
    "edge_margin": DetectorConfig(checks=CheckConfig(edge_margin=False)),
    "unseen": DetectorConfig(checks=CheckConfig(unseen=False)),
    "across_offset": DetectorConfig(checks=CheckConfig(across_offset_veto=False)),
    "split_fallback": DetectorConfig(split_when_all_vetoed=False),
    "square_to_outline": DetectorConfig(),
    "answer_reranker": DetectorConfig(),
    "piece_centres": DetectorConfig(piece_centres=False),
    "piece_profiles": DetectorConfig(),
}
#: The re-ranker the ``answer_reranker`` switch turns on.
RERANKER = Path(__file__).resolve().parents[1] / "reports" / "studies" / "state_candidates" / "reranker.json"
#: A switch that the default configuration leaves off: its configuration when on.
ON = {
    "square_to_outline": lambda: DetectorConfig(square_to_outline=True),
    "answer_reranker": lambda: DetectorConfig(answer_ranker=AnswerRanker.load(RERANKER)),
    "piece_profiles": lambda: DetectorConfig(checks=CheckConfig(piece_profiles=True)),
}


def _median(values: list[float]) -> float:
    return round(float(np.median(values)), 3)


def run(store_path: Path, runs: int, out: Path, switch: str = "stage", cornell: list[str] | None = None) -> dict:
    stored = ModelStore(store_path).load("grasp-forest")
    if switch == "stage" and stored.model.execution_ranker is None:
        raise SystemExit(f"{stored.name} {stored.version} has no execution stage: nothing to measure")
    on = ON[switch]() if switch in ON else DetectorConfig()
    detectors = {"on": GraspDetector(stored.model, on), "off": GraspDetector(stored.model, SWITCHES[switch])}
    gripper = Gripper.preset("rethink_electric")
    if cornell:  # other Cornell frames than the serving benchmark's (e.g. where a switch acts)
        dataset = CornellDataset(SHARED_DATA / "cornell")
        frames, source = [dataset.load(s) for s in cornell], f"cornell {', '.join(cornell)}"
    else:
        frames, source = samples()
    results = {}
    for sample in frames:
        if sample.frame.intrinsics is None:
            continue  # no metres: the stage does not act
        times: dict[str, list[float]] = {name: [] for name in detectors}
        same_best = 0
        for round_ in range(WARMUP + runs):
            order = list(detectors) if round_ % 2 == 0 else list(reversed(detectors))
            best = {}
            for name in order:
                start = time.perf_counter()
                detection = detectors[name].detect(sample.frame, top_k=TOP_K, gripper=gripper)
                elapsed = (time.perf_counter() - start) * 1000.0
                best[name] = detection.best.rectangle
                if round_ >= WARMUP:
                    times[name].append(elapsed)
            same_best += round_ >= WARMUP and best["on"] == best["off"]
        differences = [a - b for a, b in zip(times["on"], times["off"], strict=True)]
        results[sample.sample_id] = {
            f"{switch}_on_median_ms": _median(times["on"]),
            f"{switch}_off_median_ms": _median(times["off"]),
            "paired_difference_median_ms": _median(differences),
            "same_best_grasp": same_best == runs,
        }
    report = {
        "frames": source,
        "switch": switch,
        "model": f"{stored.name} {stored.version}",
        "gripper": "rethink_electric",
        "top_k": TOP_K,
        "runs": runs,
        "machine": machine(),
        "per_frame": results,
    }
    return write_report(report, out)


def main(argv: list[str] | None = None) -> int:
    parser = benchmark_parser(__doc__, "reports/bench_runs/execution_pair.json")
    parser.add_argument("--runs", type=int, default=40)
    parser.add_argument("--switch", choices=sorted(SWITCHES), default="stage", help="what is turned on and off")
    parser.add_argument("--cornell", nargs="+", metavar="SAMPLE", help="these Cornell frames (e.g. pcd0109) instead")
    args = parser.parse_args(argv)
    report = run(args.store, args.runs, args.out, args.switch, args.cornell)
    on, off = f"{args.switch}_on_median_ms", f"{args.switch}_off_median_ms"
    for frame, r in report["per_frame"].items():
        print(
            f"{frame}: on {r[on]:.1f} ms, off {r[off]:.1f} ms, paired "
            f"{r['paired_difference_median_ms']:+.2f} ms (same best: {r['same_best_grasp']})"
        )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
