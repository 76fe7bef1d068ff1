"""The development CV of issue #32's plan (``reports/studies/executable/plan.md``): v0006's recipe against the
recipe with the learnt second stage, seeds 0–2, on Cornell + Jacquard + the simulated Baxter's trials.

    .venv/bin/python studies/executable_cv.py run TRIALS_DIR     # the six runs (skips those already written)
    .venv/bin/python studies/executable_cv.py summary            # pools them into summary.md / summary.json

Each run is ``python -m app.training.evaluate … --folds 5`` (detection as served, no gripper) into
``reports/studies/executable/{recipe}_s{seed}/``; the summary reads their ``summary.json`` files.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "reports" / "studies" / "executable"
DATA = ROOT.parent / "shared" / "data"
RECIPES = {"v0006": {"geometric_ranking": False}, "second_stage": {"geometric_ranking": True}}
SEEDS = (0, 1, 2)
REAL = ("cornell", "jacquard")


def run(trials: Path) -> None:
    datasets = [DATA / "cornell", DATA / "jacquard", DATA / "jacquard-more", trials]
    for seed in SEEDS:
        for recipe, fields in RECIPES.items():
            out = OUT / f"{recipe}_s{seed}"
            if (out / "summary.json").is_file():
                continue
            with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as config:
                json.dump({**fields, "seed": seed}, config)
            command = [sys.executable, "-m", "app.training.evaluate", "--folds", "5", "--config", config.name]
            command += [arg for path in datasets for arg in ("--dataset", str(path))] + ["--out", str(out)]
            print(" ".join(command), flush=True)
            subprocess.run(command, cwd=ROOT, check=True)


def summary() -> dict:
    rows: dict[str, dict] = {}
    for recipe in RECIPES:
        per_seed = {}
        for seed in SEEDS:
            path = OUT / f"{recipe}_s{seed}" / "summary.json"
            if path.is_file():
                body = json.loads(path.read_text())["per_dataset"]
                per_seed[seed] = {name: body[name]["correct_images"] for name in REAL if name in body}
                per_seed[seed]["images"] = {name: body[name]["images"] for name in REAL if name in body}
        rows[recipe] = per_seed
    pooled = {
        recipe: {name: sum(s[name] for s in seeds.values()) for name in REAL} for recipe, seeds in rows.items() if seeds
    }
    for recipe in pooled:  # the best grasps' ECE over the real images of every seed
        from app.training.reliability import reliability

        found = [
            row
            for seed in SEEDS
            if (OUT / f"{recipe}_s{seed}" / "images.csv").is_file()
            for row in csv.DictReader((OUT / f"{recipe}_s{seed}" / "images.csv").open())
            if row["dataset"] in REAL and row["found"] == "True"
        ]
        calibration = reliability([float(r["probability"]) for r in found], [r["correct"] == "True" for r in found])
        pooled[recipe]["ece_best_grasp"] = round(calibration["ece"], 4)
        pooled[recipe]["best_grasps"] = len(found)
    result = {"per_seed": rows, "pooled": pooled, "seeds": list(SEEDS)}
    (OUT / "summary.json").write_text(json.dumps(result, indent=2) + "\n")
    header = "| recipe | Cornell, seeds 0 / 1 / 2 | Jacquard, seeds 0 / 1 / 2 | pooled real images | ECE, best grasp |"
    lines = [header, "|---|---|---|---:|---:|"]
    for recipe, seeds in rows.items():
        if not seeds:
            continue
        cornell = " / ".join(str(seeds[s]["cornell"]) for s in SEEDS if s in seeds)
        jacquard = " / ".join(str(seeds[s]["jacquard"]) for s in SEEDS if s in seeds)
        total = pooled[recipe]["cornell"] + pooled[recipe]["jacquard"]
        images = sum(sum(seeds[s]["images"].values()) for s in seeds)
        ece = pooled[recipe]["ece_best_grasp"]
        lines.append(f"| {recipe} | {cornell} | {jacquard} | {total} of {images} | {ece} |")
    (OUT / "summary.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return result


if __name__ == "__main__":
    if len(sys.argv) >= 2 and sys.argv[1] == "run" and len(sys.argv) == 3:
        run(Path(sys.argv[2]))
    elif sys.argv[1:] == ["summary"]:
        summary()
    else:
        raise SystemExit(__doc__)
