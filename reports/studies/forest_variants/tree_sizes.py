"""Tree nodes and pickled size of the shipped forest against leaves of at least 10 rows, on one cached fold.

    .venv/bin/python reports/studies/forest_variants/tree_sizes.py CACHE_DIR OUT_JSON

CACHE_DIR is a ``c<seed>/`` folder of ``cache_folds.py`` (fold 0 is used); the forests are those of
``refit_variants.py``'s ``base`` and ``leaf10`` with the first forest seed.
"""

from __future__ import annotations

import json
import pickle
import sys
from pathlib import Path

import numpy as np

from app.training.train import TrainingConfig, _forest


def main(cache: Path, out: Path) -> None:
    with open(cache / "fold0.pkl", "rb") as handle:
        cached = pickle.load(handle)
    rows = np.ascontiguousarray(np.load(cache / "X0.npy", mmap_mode="r")[:, cached["cols"]])
    labels = np.load(cache / "y0.npy")
    sizes = {}
    for leaf in (1, 10):
        forest = _forest(TrainingConfig(seed=0))
        forest.set_params(min_samples_leaf=leaf, random_state=0)
        forest.fit(rows, labels)
        sizes[f"min_samples_leaf_{leaf}"] = {
            "tree_nodes": int(sum(tree.tree_.node_count for tree in forest.estimators_)),
            "pickle_bytes": len(pickle.dumps(forest)),
        }
    report = {"cache": str(cache), "fold": 0, "rows": int(rows.shape[0]), "columns": int(rows.shape[1]), **sizes}
    out.write_text(json.dumps(report, indent=1))
    print(json.dumps(report))


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))
