"""A published model's forest with its execution stage fitted anew on other trials, into a scratch store::

    PYTHONPATH=. .venv/bin/python studies/refit_stage.py --from model_store --version v0009 \\
        --trials DIR [DIR ...] --store SCRATCH_STORE [--features NAME,NAME,...]

The forest, the scorer and the calibration are the published version's, unchanged (training them again from the
files gives the same fingerprint, but needs the forest's own simulated trials, which are not kept); only the stage
(:func:`app.training.execution_trials.fit_from_trials`, the version's own stage's features unless ``--features``
names others) is fitted on ``--trials`` (folders of ``python -m clients.baxter_sim.collect --pick spread``).
Published as the next version of the same name in ``--store``, with the source version and the stage's evidence in
its metadata. For a study's
candidate; the shipped model is made by ``make model``.
"""

from __future__ import annotations

import argparse
import copy
from pathlib import Path

from app.store import ModelStore
from app.training.execution_trials import fit_from_trials

NAME = "grasp-forest"


def refit(source: Path, version: str, trials: list[Path], store: Path, features: tuple[str, ...] | None = None) -> str:
    """Publish ``source``'s ``version`` with a stage fitted on ``trials`` into ``store`` (of ``features``; ``None``:
    the version's own stage's); returns the new version."""
    stored = ModelStore(source).load(NAME, version)
    model = copy.copy(stored.model)
    model.execution_ranker = None
    forest_fingerprint = model.fingerprint()
    features = features or tuple(stored.metadata["execution_stage"]["features"])
    model.execution_ranker, evidence = fit_from_trials(trials, forest_fingerprint, features)
    kept = ("config", "datasets", "locked_objects", "selected_features", "selected_per_group", "training_rows")
    metadata = {key: stored.metadata[key] for key in kept if key in stored.metadata}
    metadata.update(
        execution_stage=evidence,
        refitted_from=f"{NAME}/{version} ({stored.metadata.get('model_fingerprint')})",
        model_fingerprint=model.fingerprint(),
    )
    published = ModelStore(store).publish(NAME, model, metadata)
    counts = f"{evidence['trials']} trials ({evidence['lifted']} lifted)"
    print(f"{published.name}/{published.version} in {store}: {counts},")
    print(f"  CV AUC by seed {evidence['cv_auc_by_seed']}, weights per sd {evidence['weights_per_sd']}")
    print(f"  the trials' model is this forest: {evidence['trials_model_matches']}; fingerprint {model.fingerprint()}")
    return published.version


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="studies/refit_stage.py", description=__doc__.split("\n")[0])
    parser.add_argument("--from", dest="source", type=Path, default=Path("model_store"))
    parser.add_argument("--version", default="v0009")
    parser.add_argument("--trials", type=Path, nargs="+", required=True)
    parser.add_argument("--store", type=Path, required=True)
    parser.add_argument(
        "--features",
        default=None,
        help="the stage's features, comma-separated, in app.core.execution_ranking.FEATURE_NAMES (default: the "
        "version's own stage's)",
    )
    args = parser.parse_args(argv)
    features = tuple(args.features.split(",")) if args.features else None
    refit(args.source, args.version, args.trials, args.store, features)


if __name__ == "__main__":
    main()
