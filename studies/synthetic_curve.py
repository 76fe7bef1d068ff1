"""Issue #33's learning curve: real development top-1 against the number of synthetic objects added to training
(plan: ``reports/studies/synthetic_curve/plan.md``).

    PYTHONPATH=. .venv/bin/python studies/synthetic_curve.py run SEED N [SYNTH_DIR] [--share S]  # 5-fold CV
    PYTHONPATH=. .venv/bin/python studies/synthetic_curve.py summary [--plot PNG]    # the table (and a plot)

The Cornell + Jacquard development images (locked objects out) are split into the 5 object-wise folds of
``fold_of_samples`` (the same folds for every N, since they are assigned on the real images alone). Every fold trains
the shipped recipe (``TrainingConfig(seed=SEED)``) on its real training images **plus** the frames of N synthetic
objects, one frame each: the first N of the synthetic folder's distinct objects (``objects.csv``) in an order
shuffled by SEED, so the N = 100 objects of a seed are among its N = 300, and those among its N = 1000. Only the
fold's held-out *real* images are tested (served detection, no gripper, the rectangle metric): a synthetic frame
never counts. ``--share S`` keeps that share of each synthetic frame's training rows
(``ExampleConfig.synthetic_row_share``, drawn per frame), the issue's way to train on many frames at the cost of
fewer. Each held-out image's outcome goes to ``reports/studies/synthetic_curve/n{N}_s{SEED}.json``
(``n{N}_s{SEED}_r{100·S}.json`` with a share) after every fold, with the fold's wall time and the process's peak
memory, so that a stopped run resumes where it stopped.
Models are not kept. ``SYNTH_DIR`` defaults to ``build/synth-5000`` (``make synth SYNTH_FRAMES=5000
SYNTH_OUT=build/synth-5000 SYNTH_SEED=0``).
"""

from __future__ import annotations

import csv
import json
import resource
import shutil
import sys
import time
from pathlib import Path

import numpy as np
from folders import dataset_folders  # studies/folders.py, on sys.path as the script's own folder
from learning_curve import held_out_outcomes as served  # (studies/learning_curve.py)

from app.datasets.sample import GraspSample
from app.training.examples import ExampleConfig
from app.training.samples import fold_of_samples, load_samples
from app.training.train import TrainingConfig

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "reports" / "studies" / "synthetic_curve"
DEFAULT_SYNTH = ROOT / "build" / "synth-5000"
FOLDS = 5
FRAME_FILES = ("r.png", "d.tiff", "cpos.txt", "cneg.txt", "scene.json")


def drawn_frames(synth: Path, seed: int, n: int) -> list[tuple[str, str]]:
    """(sample, object) of the first frame of each of the first ``n`` distinct objects, in an order shuffled by
    ``seed`` (nested in ``n`` for one seed)."""
    with (synth / "objects.csv").open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    first: dict[str, str] = {}
    for row in rows:
        first.setdefault(row["object"], row["sample"])
    objects = sorted(first)
    if n > len(objects):
        raise SystemExit(f"{synth} holds {len(objects)} distinct objects, fewer than {n}")
    order = np.random.default_rng([seed, 33]).permutation(len(objects))
    return [(first[objects[i]], objects[i]) for i in order[:n]]


def subset_folder(synth: Path, frames: list[tuple[str, str]], where: Path) -> Path:
    """A dataset folder of just ``frames`` (symbolic links to the synthetic folder's files), readable by the
    Cornell reader: its own ``objects.csv`` and ``intrinsics.csv``, the original ``dataset.json``."""
    if where.exists():
        shutil.rmtree(where)
    where.mkdir(parents=True)
    keep = {sample for sample, _ in frames}
    for sample in keep:
        for suffix in FRAME_FILES:
            (where / f"{sample}{suffix}").symlink_to((synth / f"{sample}{suffix}").resolve())
    with (where / "objects.csv").open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["sample", "object"])
        writer.writerows(sorted(frames))
    with (synth / "intrinsics.csv").open(newline="") as source, (where / "intrinsics.csv").open("w") as target:
        lines = source.read().splitlines()
        target.write("\n".join([lines[0], *(line for line in lines[1:] if line.split(",")[0] in keep)]) + "\n")
    shutil.copy(synth / "dataset.json", where / "dataset.json")
    return where


def held_out_outcomes(train: list[GraspSample], test: list[GraspSample], seed: int, share: float = 1.0) -> list[dict]:
    """Train the shipped recipe (keeping ``share`` of each synthetic frame's rows) on ``train`` and judge the
    served best grasp of each real ``test`` image (the Cornell learning curve's own training and judging), with each
    image's dataset."""
    datasets = {sample.sample_id: sample.dataset for sample in test}
    keys = ("sample_id", "dataset", "object_id", "correct", "probability")
    config = TrainingConfig(seed=seed, examples=ExampleConfig(synthetic_row_share=share))
    outcomes = served(train, test, seed, config)
    return [{k: ({**o, "dataset": datasets[o["sample_id"]]})[k] for k in keys} for o in outcomes]


def run_name(n: int, seed: int, share: float) -> str:
    return f"n{n}_s{seed}" + ("" if share == 1.0 else f"_r{round(100 * share)}")


def run(seed: int, n: int, synth: Path, share: float = 1.0) -> None:
    real = load_samples(dataset_folders())
    synthetic: list[GraspSample] = []
    if n:
        folder = subset_folder(synth, drawn_frames(synth, seed, n), ROOT / "build" / f"synthetic_curve_n{n}_s{seed}")
        synthetic = load_samples([folder])
        assert all(s.synthetic for s in synthetic), "the synthetic folder's dataset.json must say synthetic: true"
    assignment = fold_of_samples(real, FOLDS, "object")
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / f"{run_name(n, seed, share)}.json"
    done: dict[str, dict] = json.loads(path.read_text()) if path.exists() else {}
    for fold in range(FOLDS):
        if str(fold) in done:
            continue
        train = [s for s, f in zip(real, assignment, strict=True) if f != fold] + synthetic
        test = [s for s, f in zip(real, assignment, strict=True) if f == fold]
        started = time.perf_counter()
        outcomes = held_out_outcomes(train, test, seed, share)
        done[str(fold)] = {
            "synthetic_frames": len(synthetic),
            "synthetic_row_share": share,
            "synthetic_objects": len({s.object_id for s in synthetic}),
            "real_training_images": len(train) - len(synthetic),
            "wall_s": round(time.perf_counter() - started, 1),
            "peak_rss_gb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20, 2),
            "outcomes": outcomes,
        }
        path.write_text(json.dumps(done, indent=1))
        right = sum(o["correct"] for o in outcomes)
        print(path.stem, "fold", fold, f"{right}/{len(test)}", f"{done[str(fold)]['wall_s']} s", flush=True)
    outcomes = [o for entry in done.values() for o in entry["outcomes"]]
    print(path.stem, "total", sum(o["correct"] for o in outcomes), "of", len(outcomes), flush=True)


def arm_of(stem: str) -> tuple[str, int]:
    """The arm (``"300"``, ``"1000 r30"``: N and, with a share, its rows' percentage) and the seed of a run file."""
    parts = stem.split("_")
    arm = parts[0][1:] + (f" r{parts[2][1:]}" if len(parts) > 2 else "")
    return arm, int(parts[1][1:])


def objects_of(arm: str) -> int:
    return int(arm.split()[0])


def summary() -> dict[str, dict[int, dict]]:
    """One row per arm (N, and its rows' share when not all): right images per dataset and seed, pooled, and the
    folds' mean wall time."""
    table: dict[str, dict[int, dict]] = {}
    for path in sorted(OUT.glob("n*_s*.json")):
        arm, seed = arm_of(path.stem)
        folds = json.loads(path.read_text())
        if len(folds) < FOLDS:
            continue
        outcomes = [o for entry in folds.values() for o in entry["outcomes"]]
        table.setdefault(arm, {})[seed] = {
            "cornell": sum(o["correct"] for o in outcomes if o["dataset"] == "cornell"),
            "jacquard": sum(o["correct"] for o in outcomes if o["dataset"] == "jacquard"),
            "images": {d: sum(o["dataset"] == d for o in outcomes) for d in ("cornell", "jacquard")},
            "fold_wall_s": float(np.mean([entry["wall_s"] for entry in folds.values()])),
            "peak_rss_gb": max(entry["peak_rss_gb"] for entry in folds.values()),
        }
    table = dict(sorted(table.items(), key=lambda item: (objects_of(item[0]), item[0])))
    print("| synthetic objects | Cornell, seeds 0 / 1 / 2 | Jacquard, seeds 0 / 1 / 2 | pooled | fold wall (s) |")
    print("|---:|---|---|---:|---:|")
    for arm, seeds in table.items():
        cells = []
        for dataset in ("cornell", "jacquard"):
            cells.append(" / ".join(str(seeds[s][dataset]) if s in seeds else "—" for s in (0, 1, 2)))
        pooled = sum(v["cornell"] + v["jacquard"] for v in seeds.values())
        images = sum(sum(v["images"].values()) for v in seeds.values())
        wall = np.mean([v["fold_wall_s"] for v in seeds.values()])
        print(f"| {arm} | {cells[0]} | {cells[1]} | {pooled} of {images} | {wall:.0f} |")
    (OUT / "summary.json").write_text(json.dumps(table, indent=1))
    return table


def plot(table: dict[str, dict[int, dict]], path: str) -> None:
    """Real development top-1 (%) against the synthetic objects added, one point per seed and dataset, the mean of
    the seeds joined (the arms that keep every row); arms with fewer than three seeds drawn hollow, arms that keep
    a share of the synthetic rows as squares (their mean outlined)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(6.4, 4.0))
    for dataset, colour in (("cornell", "tab:blue"), ("jacquard", "tab:orange")):
        xs, means = [], []
        for arm, seeds in table.items():
            n = objects_of(arm)
            rates = [100 * v[dataset] / v["images"][dataset] for v in seeds.values()]
            full = len(rates) >= 3
            marker = "o" if arm == str(n) else "s"
            axis.scatter(
                [n] * len(rates), rates, color=colour, alpha=0.5, facecolors=colour if full else "none", marker=marker
            )
            if arm == str(n):
                xs.append(n)
                means.append(float(np.mean(rates)))
            else:
                share = arm.split()[1][1:]
                axis.scatter([n], [float(np.mean(rates))], color=colour, marker="s", s=90, edgecolors="black",
                             label=f"{dataset}, {share} % of the synthetic rows (mean)")  # fmt: skip
        axis.plot(xs, means, color=colour, marker="o", label=f"{dataset} (mean of the seeds)")
    axis.set_xscale("symlog", linthresh=100)
    ticks = sorted({objects_of(arm) for arm in table})
    axis.set_xticks(ticks, [str(n) for n in ticks])
    axis.minorticks_off()
    axis.set_xlabel("synthetic objects added to training (one frame each)")
    axis.set_ylabel("top-1 on the held-out real images (%)")
    axis.set_title("Object-wise 5-fold CV, real development images only")
    axis.grid(alpha=0.3)
    axis.legend(fontsize="small")
    figure.tight_layout()
    figure.savefig(path, dpi=120)


if __name__ == "__main__":
    if sys.argv[1] == "run":
        args = sys.argv[2:]
        share = 1.0
        if "--share" in args:
            at = args.index("--share")
            share = float(args[at + 1])
            del args[at : at + 2]
        run(int(args[0]), int(args[1]), Path(args[2]) if len(args) > 2 else DEFAULT_SYNTH, share)
    elif sys.argv[1] == "summary":
        found = summary()
        if len(sys.argv) > 3 and sys.argv[2] == "--plot":
            plot(found, sys.argv[3])
    else:
        raise SystemExit(f"unknown mode {sys.argv[1]!r}: run or summary")
