"""Expected top-1 of each variant and ranking in ``outcomes/`` (``rerank_boosted.py``'s files) → ``summary.json``.

    python reports/studies/listwise/summarize.py

Each outcome is one test image under one model seed; a count is the mean over the 4 model seeds, summed over the
folds, per pipeline seed and dataset. ``binary_fast`` ran for pipeline seed 0 only (stopped then).
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

HERE = Path(__file__).parent
SEEDS_PER_VARIANT = 4


def main() -> None:
    counts: dict[str, dict[str, dict[str, float]]] = defaultdict(lambda: defaultdict(lambda: defaultdict(float)))
    for path in sorted((HERE / "outcomes").glob("*.json")):
        variant, rest = path.stem.rsplit("_s", 1)
        seed = rest.split("_f")[0]
        for outcome in json.loads(path.read_text()):
            for tag in ("w0", "blend", "mean", "forest"):
                if tag in outcome:
                    key = f"seed{seed}"
                    counts[f"{variant}/{tag}"][key][outcome["dataset"]] += outcome[tag] / SEEDS_PER_VARIANT
    summary = {
        "what": (
            "expected top-1 (rectangle metric) of the C+J development images (locked objects out) when each "
            "object-wise fold's first-step candidates are re-ranked by a model refitted on that fold's training "
            "rows, 4 model seeds; tags: w0 the variant alone, blend its within-image rank plus the forest's, "
            "mean the mean of the two probabilities, forest the shipped forest refitted in the same run"
        ),
        "rankings": {
            name: {
                **{seed: {d: round(v, 2) for d, v in sorted(per.items())} for seed, per in sorted(seeds.items())},
                "total": round(sum(sum(per.values()) for per in seeds.values()), 2),
            }
            for name, seeds in sorted(counts.items())
        },
    }
    (HERE / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")


if __name__ == "__main__":
    main()
