"""Fit a :class:`GraspModel` from training rows: feature selection, the weighted forest, the first-step scorer.

Feature selection (the thesis's rule, in effect): fit the configured forest, unweighted, on all features and keep
those whose impurity importance is at least the mean importance (scikit-learn's ``SelectFromModel`` "mean"
threshold). On the 70 Cornell images this keeps ~720 of 2110 features (the thesis kept 715). ``max_features =
"log2"`` then means log2 of the *selected* count, as in the thesis.
"""

from __future__ import annotations

import json
import logging
import threading
import tomllib
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
from joblib import Parallel, delayed
from numpy.typing import NDArray
from sklearn.linear_model import LogisticRegression
from sklearn.preprocessing import StandardScaler
from threadpoolctl import threadpool_limits

from app.core.boosting import BoostedTrees, BoosterSettings
from app.core.calibration import CalibrationMethod
from app.core.detector import DetectorConfig, GraspDetector
from app.core.execution_ranking import FEATURE_NAMES as EXECUTION_FEATURES
from app.core.execution_ranking import FEATURES_BEFORE_EDGE_MARGIN, readable_features
from app.core.features.registry import feature_groups, feature_set
from app.core.foreground import Foreground, ForegroundConfig
from app.core.forest import WeightedRandomForestClassifier
from app.core.grasp_model import GraspModel
from app.core.linear_scorer import ADDITIVE_COLUMNS, StripLinearScorer
from app.core.scale import ScaleConfig
from app.core.search import SearchConfig
from app.datasets.sample import GraspSample
from app.errors import NoObjectFound
from app.training.canonical_samples import canonical_sample, rescaled_sample
from app.training.examples import ExampleConfig
from app.training.foreground_memo import ForegroundMemo
from app.training.labelled_features import LabelledFeatures, training_rows
from app.training.ranking_oof import choose_ranking

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class ForestConfig:
    """The weighted forest's parameters (thesis defaults)."""

    n_estimators: int = 64
    criterion: str = "gini"
    max_features: str | int | float | None = "log2"
    max_depth: int | None = None
    min_samples_split: int = 2
    # The fewest training rows a leaf may hold (1: grown out fully, the thesis's forest).
    min_samples_leaf: int = 1
    bootstrap: bool = False
    weighting: Literal["none", "accuracy", "thesis"] = "thesis"
    validation_fraction: float = 0.2

    def __post_init__(self) -> None:
        _check_int("forest.n_estimators", self.n_estimators, 1, 4096)
        _check_int("forest.min_samples_split", self.min_samples_split, 2, 10**6)
        _check_int("forest.min_samples_leaf", self.min_samples_leaf, 1, 10**6)
        if self.max_depth is not None:
            _check_int("forest.max_depth", self.max_depth, 1, 1000)
        _check_choice("forest.criterion", self.criterion, ("gini", "entropy", "log_loss"))
        _check_choice("forest.weighting", self.weighting, ("none", "accuracy", "thesis"))
        if not (isinstance(self.validation_fraction, int | float) and 0.0 <= self.validation_fraction < 1.0):
            raise ValueError(f"forest.validation_fraction must be in [0, 1), got {self.validation_fraction!r}")


@dataclass(frozen=True)
class TrainingConfig:
    """Everything a training run depends on; recorded in the model's metadata."""

    seed: int = 0
    # Beyond the thesis: its features and the context features (app.core.features.context); "thesis-v1" is the
    # thesis's own, and app/training/configs/thesis-v1.json its whole configuration.
    feature_set: str = "plus-v1"
    examples: ExampleConfig = field(default_factory=ExampleConfig)
    mirror: bool = True
    # Mirror copies of a robot's trial frames too (the simulated Baxter's), or only the labelled datasets' frames
    # (False, the default since v0005: fewer rows and a faster training, with no difference on Cornell + Jacquard
    # that three seeds of the object-wise CV could show; runs nomirror_sim_* of reports/studies).
    mirror_trials: bool = False
    forest: ForestConfig = field(default_factory=ForestConfig)
    # Boosted trees beside the forest, on the same selected features, their probability averaged with the forest's
    # (app.core.boosting; beyond the thesis). None, the default: the forest alone. Off: in three seeds of the
    # object-wise CV they gained without the simulated trials but not with them, the shipped data, and they lengthen
    # the training (runs booster_* of reports/studies and its README).
    booster: BoosterSettings | None = None
    select_features: bool = True
    # Feature groups (app.core.features.registry.feature_groups, e.g. "vfh") the forest never reads: left out before
    # the selection, so its threshold is the mean importance of the rest. Empty: every group, as the thesis.
    excluded_feature_groups: tuple[str, ...] = ()
    # The share of the rows the feature-selection forest grows on: a random subset drawn once with the seed, the same
    # for every tree. Half since v0006 (1: every row, as before), for the training's time: the selection only ranks
    # features, and three seeds of the object-wise CV showed no loss (runs f32half_sim_* of reports/studies).
    selection_rows: float = 0.5
    # Two rounds of the search's own candidates (hard negatives, and the positives it finds) rather than the one of
    # earlier versions: in three seeds of the object-wise CV on Cornell and Jacquard (reports/studies/README.md,
    # runs base_* and r2_*) more of Jacquard's left-out views came out right in every seed, Cornell's the same.
    search_rounds: int = 2
    # The first step's candidates shared out among the openings (app.core.search, SearchConfig.per_opening), as
    # detection has them since the stop after v0006 was shipped: in the search rounds (search_per_opening) and in
    # the ranking study's held-out searches (ranking_per_opening). False (the defaults, v0006's recipe): the plain
    # top 100, which favours small openings. The quota in the search rounds lost held-out images in three seeds of
    # the Cornell + Jacquard object-wise CV (reports/studies/refine/), so they stay plain.
    search_per_opening: bool = False
    ranking_per_opening: bool = False
    scorer_c: float = 0.05
    # The scorer's solver: scikit-learn's L-BFGS on float32 rows (the default since v0006: half the memory each pass
    # reads, stopping where the float64 run stops to within rounding), on float64 rows ("lbfgs", v0005 and before),
    # or Newton steps with a Cholesky solve on float32 rows ("newton-cholesky": to nearer the optimum than L-BFGS
    # stops; app/training/configs/fast.json).
    scorer_solver: Literal["lbfgs", "lbfgs-float32", "newton-cholesky"] = "lbfgs-float32"
    # BLAS threads of the scorer's fit (None, the default: the BLAS library's own count, one per core). Its sums are
    # split between the threads, so the count changes the coefficients in their last bits, and with them the
    # search's candidates and the model: with a fixed count the model no longer depends on the machine's cores.
    # One thread trained faster but got fewer development images right over three seeds of the object-wise CV
    # (runs blas1_sim_* of reports/studies and its README), so it is not the default.
    scorer_blas_threads: int | None = None
    cv_folds: int = 5
    n_jobs: int = -1
    # The canonical scale frames are brought to before anything is learnt (app.core.scale); {"mode": "none"} uses
    # every frame at its own pixel scale, as the thesis did.
    scale: ScaleConfig = field(default_factory=ScaleConfig)
    # Rescaled copies of every canonical training frame, by these factors (scale augmentation; empty: none).
    scale_augment: tuple[float, ...] = ()
    # The automatic foreground's cues (app.core.foreground): {"support_outline": false, "table_contrast": false}
    # is the foreground as it was before the support surface.
    foreground: ForegroundConfig = field(default_factory=ForegroundConfig)
    # The search's sizes without a gripper: every pair of these percentiles of the training positives' openings
    # and jaws (app.core.sizes), weighted so every image counts alike ("image") or not ("positive", the thesis's).
    # Six openings rather than the thesis's four (10, 37, 63, 90): run sizes6_corn of reports/studies against
    # fg3_corn; more of Cornell's labels lie within 25 % of a searched opening.
    opening_percentiles: tuple[float, ...] = (5, 23, 41, 59, 77, 95)
    jaw_percentiles: tuple[float, ...] = (25, 75)
    size_weighting: Literal["image", "positive"] = "image"
    # The ranking's blend weight (None: chosen on out-of-fold candidates, app.training.ranking_oof; 0 ranks by the
    # forest alone, as the thesis did) and the folds of that study, which also fits the probability calibration
    # (0: no study, no calibration, and the weight below or 0.075).
    first_step_weight: float | None = None
    ranking_folds: int = 3
    calibration: CalibrationMethod = "platt"
    # The ranking's learnt second stage over the blend and each rectangle's geometry against the object
    # (app.core.geometric_ranking), fitted in the ranking study (ranking_folds ≥ 2) on out-of-fold candidates, the
    # robot's trials' tried rectangles included. Off by default: on the shipped data it ranked the study's own
    # out-of-fold candidates worse at top-1 than the blend (0.828 against 0.860 of 93 labelled images), and the
    # simulator's service top-1 was 54 against 55 of 60 tuning seeds (reports/studies/executable/).
    geometric_ranking: bool = False
    # The execution stage's features (app.core.execution_ranking.FEATURE_NAMES, in its order) when the training is
    # given a robot's trials: v0009's five. With the plates' edge margin beside them the stage's CV on the trials
    # improved, but it lost on the simulator's tuning tables (reports/studies/edge_margin_probe/).
    execution_stage_features: tuple[str, ...] = FEATURES_BEFORE_EDGE_MARGIN

    def __post_init__(self) -> None:
        """Values a run could only fail on later (a job minutes in), refused when the config is made."""
        _check_int("seed", self.seed, 0, 2**32 - 1)
        _check_int("search_rounds", self.search_rounds, 0, 10)
        _check_int("cv_folds", self.cv_folds, 2, 50)
        _check_int("ranking_folds", self.ranking_folds, 0, 50)
        if self.ranking_folds == 1:
            raise ValueError("ranking_folds must be 0 (no ranking study) or at least 2, got 1")
        if not isinstance(self.n_jobs, int) or isinstance(self.n_jobs, bool) or self.n_jobs == 0:
            raise ValueError(f"n_jobs must be a non-zero integer (-1: every core), got {self.n_jobs!r}")
        try:
            names = feature_set(self.feature_set).names
        except KeyError as error:
            raise ValueError(error.args[0]) from None
        groups = feature_groups(names)
        excluded = self.excluded_feature_groups
        if not isinstance(excluded, tuple) or not all(isinstance(g, str) and g in groups for g in excluded):
            known = f"{self.feature_set}: {', '.join(groups)}"
            raise ValueError(f"excluded_feature_groups must name groups of the feature set ({known}), got {excluded!r}")
        if set(excluded) >= set(groups):
            raise ValueError("excluded_feature_groups leaves the forest no feature")
        stage = self.execution_stage_features
        if not readable_features(stage):
            raise ValueError(
                f"execution_stage_features must be some of {', '.join(EXECUTION_FEATURES)} in that order, got {stage!r}"
            )
        if self.booster is not None and not isinstance(self.booster, BoosterSettings):
            raise ValueError(f"booster must be null or the booster's settings, got {self.booster!r}")
        _check_choice("calibration", self.calibration, ("platt", "isotonic"))
        _check_choice("scorer_solver", self.scorer_solver, ("lbfgs", "lbfgs-float32", "newton-cholesky"))
        if self.scorer_blas_threads is not None:
            _check_int("scorer_blas_threads", self.scorer_blas_threads, 1, 1024)
        for key in (
            "mirror",
            "mirror_trials",
            "select_features",
            "search_per_opening",
            "ranking_per_opening",
            "geometric_ranking",
        ):
            if not isinstance(getattr(self, key), bool):
                raise ValueError(f"{key} must be true or false, got {getattr(self, key)!r}")
        _check_choice("size_weighting", self.size_weighting, ("image", "positive"))
        for key in ("opening_percentiles", "jaw_percentiles"):
            values = getattr(self, key)
            if not values or not all(isinstance(v, int | float) and 0 <= v <= 100 for v in values):
                raise ValueError(f"{key} must be one or more percentiles in [0, 100], got {values!r}")
        if not all(isinstance(f, int | float) and 0.1 <= f <= 10 for f in self.scale_augment):
            raise ValueError(f"scale_augment factors must lie in [0.1, 10], got {self.scale_augment!r}")
        share = self.selection_rows
        if isinstance(share, bool) or not (isinstance(share, int | float) and 0.0 < share <= 1.0):
            raise ValueError(f"selection_rows must be a share of the rows in (0, 1], got {share!r}")
        weight = self.first_step_weight
        if weight is not None and not (isinstance(weight, int | float) and 0.0 <= weight <= 1.0):
            raise ValueError(f"first_step_weight must be null or in [0, 1], got {weight!r}")

    @classmethod
    def from_dict(cls, values: dict) -> TrainingConfig:
        """From a (nested) dict such as a parsed JSON or TOML file; unknown keys raise ``TypeError``."""
        values = dict(values)
        if "examples" in values:
            values["examples"] = ExampleConfig(**values["examples"])
        if "forest" in values:
            values["forest"] = ForestConfig(**values["forest"])
        if isinstance(values.get("booster"), dict):  # anything else but null is refused by the check
            values["booster"] = BoosterSettings(**values["booster"])
        if "scale" in values:
            values["scale"] = ScaleConfig(**values["scale"])
        if "foreground" in values:
            values["foreground"] = ForegroundConfig(**values["foreground"])
        for key in ("opening_percentiles", "jaw_percentiles"):
            if key in values:
                values[key] = tuple(float(v) for v in values[key])
        for key in ("excluded_feature_groups", "execution_stage_features"):
            if isinstance(values.get(key), list):  # anything else is refused by the check
                values[key] = tuple(values[key])
        if "scale_augment" in values:
            values["scale_augment"] = tuple(float(f) for f in values["scale_augment"])
        return cls(**values)

    @classmethod
    def from_file(cls, path: Path | None, seed: int | None = None) -> TrainingConfig:
        """From a JSON or TOML file (``None``: the defaults), with ``seed`` on top when given."""
        values: dict = {}
        if path is not None:
            text = path.read_text()
            values = tomllib.loads(text) if path.suffix == ".toml" else json.loads(text)
        if seed is not None:
            values["seed"] = seed
        return cls.from_dict(values)

    def as_dict(self) -> dict:
        """Plain-data form (for metadata)."""
        return asdict(self)


def _check_int(name: str, value: object, low: int, high: int) -> None:
    if not isinstance(value, int) or isinstance(value, bool) or not low <= value <= high:
        raise ValueError(f"{name} must be an integer in [{low}, {high}], got {value!r}")


def _check_choice(name: str, value: object, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(choices)}, got {value!r}")


def _forest(config: TrainingConfig, weighting: str | None = None) -> WeightedRandomForestClassifier:
    f = config.forest
    return WeightedRandomForestClassifier(
        n_estimators=f.n_estimators,
        criterion=f.criterion,
        max_features=f.max_features,
        max_depth=f.max_depth,
        min_samples_split=f.min_samples_split,
        min_samples_leaf=f.min_samples_leaf,
        bootstrap=f.bootstrap,
        weighting=weighting or f.weighting,  # type: ignore[arg-type]
        validation_fraction=f.validation_fraction,
        n_jobs=config.n_jobs,
        random_state=config.seed,
    )


def readable_columns(config: TrainingConfig) -> NDArray[np.intp]:
    """The columns of the feature set the forest may read: all but those of ``config.excluded_feature_groups``."""
    names = feature_set(config.feature_set).names
    if not config.excluded_feature_groups:
        return np.arange(len(names))
    groups = feature_groups(names)
    return np.setdiff1d(np.arange(len(names)), np.concatenate([groups[g] for g in config.excluded_feature_groups]))


def select_columns(features: NDArray[np.float32], labels: NDArray[np.int8], config: TrainingConfig) -> NDArray[np.intp]:
    """Columns whose forest importance is at least the mean importance (see the module docstring), the forest
    grown on ``config.selection_rows`` of the rows (a seeded random subset, in their order), among the
    :func:`readable_columns`."""
    readable = readable_columns(config)
    if not config.select_features:
        return readable
    n = features.shape[0]
    kept = round(n * config.selection_rows)
    if kept < n:
        rows = np.sort(np.random.default_rng([config.seed, n]).choice(n, size=kept, replace=False))
        if len(np.unique(labels[rows])) == 2:  # a subset of one class selects nothing: keep every row then
            features, labels = features[rows], labels[rows]
    if readable.size < features.shape[1]:
        features = features[:, readable]
    importances = _forest(config, weighting="none").fit(features, labels).feature_importances_
    return readable[importances >= importances.mean()]


def fit_scorer(
    features: NDArray[np.float32],
    labels: NDArray[np.int8],
    c: float,
    seed: int,
    solver: Literal["lbfgs", "lbfgs-float32", "newton-cholesky"] = "lbfgs",
    blas_threads: int | None = None,
) -> StripLinearScorer:
    """The first-step linear scorer: L2 logistic regression on the standardised additive histograms.

    ``lbfgs`` standardises in float64 and runs scikit-learn's L-BFGS on float64 rows to its default tolerance;
    ``lbfgs-float32`` and ``newton-cholesky`` standardise in float32 (half the memory each pass reads; the means and
    spreads are accumulated in float64). ``lbfgs-float32`` runs the same L-BFGS on those rows and stops at the same
    tolerance, near where the float64 run stops; ``newton-cholesky`` takes a few Newton steps to the same optimum,
    closer to it than L-BFGS stops. ``blas_threads`` caps the BLAS threads of the fit (None: the library's own
    count), see :func:`_blas_threads`."""
    with _blas_threads(blas_threads):
        return _fit_scorer(features, labels, c, seed, solver)


#: One capped fit at a time: the cap is the BLAS library's, for the whole process, so two fits overlapping would
#: restore each other's count in the middle of a fit.
_BLAS_CAP = threading.Lock()


@contextmanager
def _blas_threads(threads: int | None) -> Iterator[None]:
    """The BLAS libraries' thread count capped at ``threads`` inside the block (None: left as it is)."""
    if threads is None:
        yield
        return
    with _BLAS_CAP, threadpool_limits(limits=threads, user_api="blas"):
        yield


def _fit_scorer(
    features: NDArray[np.float32],
    labels: NDArray[np.int8],
    c: float,
    seed: int,
    solver: Literal["lbfgs", "lbfgs-float32", "newton-cholesky"],
) -> StripLinearScorer:
    if solver in ("lbfgs-float32", "newton-cholesky"):
        additive32 = features[:, ADDITIVE_COLUMNS]
        mean = additive32.mean(axis=0, dtype=np.float64)
        spread = additive32.std(axis=0, dtype=np.float64)
        scale = np.where(spread > 0, spread, 1.0)
        additive32 -= mean.astype(np.float32)  # a fresh copy (fancy indexing), so in place is safe
        additive32 /= scale.astype(np.float32)
        if solver == "newton-cholesky":
            model = LogisticRegression(C=c, solver="newton-cholesky", max_iter=100, random_state=seed)
        else:
            model = LogisticRegression(C=c, max_iter=5000, random_state=seed)
        model.fit(additive32, labels)
    else:
        additive = features[:, ADDITIVE_COLUMNS].astype(np.float64)
        scaler = StandardScaler().fit(additive)
        mean, scale = scaler.mean_, np.where(scaler.scale_ > 0, scaler.scale_, 1.0)
        additive -= mean  # in place: the same bits as (additive - mean) / scale, without two full-size temporaries
        additive /= scale
        model = LogisticRegression(C=c, max_iter=5000, random_state=seed).fit(additive, labels)
    coef = model.coef_[0].astype(np.float64)
    return StripLinearScorer.from_standardised(coef, float(model.intercept_[0]), mean, scale)


def training_frames(samples: Sequence[GraspSample], config: TrainingConfig) -> tuple[list[GraspSample], list[bool]]:
    """The samples at the canonical scale (:mod:`app.training.canonical_samples`), then their rescaled copies, and
    which of them are copies."""
    # Frames side by side on this machine's threads (the foreground and the resampling release the GIL for most of
    # their work); each frame on its own, so the result is the same as one at a time.
    canonical = Parallel(n_jobs=config.n_jobs, require="sharedmem")(
        delayed(canonical_sample)(s, config.scale, config.foreground) for s in samples
    )
    copies = [rescaled_sample(s, factor) for factor in config.scale_augment for s in canonical]
    return canonical + copies, [False] * len(canonical) + [True] * len(copies)


def fit_model(
    rows: LabelledFeatures,
    config: TrainingConfig,
    columns: NDArray[np.intp] | None = None,
    *,
    search_only: bool = False,
) -> GraspModel:
    """Select features (unless ``columns`` are given), fit the forest (and the booster, when configured) on them and
    the scorer on the additive histograms; with ``search_only``, the scorer alone (a model that proposes candidates,
    :class:`GraspModel`)."""
    if len(np.unique(rows.labels)) < 2:
        raise ValueError("training needs both graspable and non-graspable rectangles")
    expected = feature_set(config.feature_set).size
    if rows.features.shape[1] != expected:
        raise ValueError(
            f"rows have {rows.features.shape[1]} features, feature set {config.feature_set} has {expected}"
        )
    forest: WeightedRandomForestClassifier | None = None
    booster: BoostedTrees | None = None
    if search_only:
        columns = np.zeros(0, dtype=np.intp)
        scorer = fit_scorer(
            rows.features, rows.labels, config.scorer_c, config.seed, config.scorer_solver, config.scorer_blas_threads
        )
    else:
        # The scorer is fitted in a thread beside the forest, whose trees grow with the GIL released: each fit is
        # deterministic on its own, and the model is the same as fitting them one after the other.
        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="scorer-fit") as pool:
            scorer_fit = pool.submit(
                fit_scorer,
                rows.features,
                rows.labels,
                config.scorer_c,
                config.seed,
                config.scorer_solver,
                config.scorer_blas_threads,
            )
            if columns is None:
                columns = select_columns(rows.features, rows.labels, config)
                logger.info("kept %d of %d features", columns.size, rows.features.shape[1])
            # One copy of the selected columns for both learners, row-major: fancy indexing on the second axis
            # would give a column-major copy, which the forest would copy once more into row-major order.
            selected = np.take(rows.features, columns, axis=1)
            forest = _forest(config).fit(selected, rows.labels)
            if config.booster is not None:
                booster = BoostedTrees.fit(
                    selected, rows.labels, config.booster, seed=config.seed, n_jobs=config.n_jobs
                )
            del selected
            scorer = scorer_fit.result()
    positives = rows.labels == 1
    drawn = positives & (rows.kinds == "labelled") & ~rows.rescaled
    labelled = drawn & ~rows.trial_labels
    if not labelled.any():
        # Synthetic frames alone (the sim-to-real study): their labels, drawn for the engine's gripper, are the only
        # sizes there are. Mixed with real labels they never set them (issue #33).
        labelled = drawn & rows.synthetic
        if labelled.any():
            logger.warning("no labeller's rectangle: the search's sizes come from the synthetic labels")
        else:
            raise ValueError(
                "every positive is a robot's trial: the search's sizes need a labeller's (Cornell, Jacquard) or a "
                "synthetic engine's"
            )
    weights = None
    if config.size_weighting == "image":
        _, image_of, counts = np.unique(rows.sample_ids[labelled], return_inverse=True, return_counts=True)
        weights = 1.0 / counts[image_of]
    return GraspModel(
        feature_set_name=config.feature_set,
        selected_columns=columns,
        forest=forest,
        booster=booster,
        scorer=scorer,
        positive_sizes_px=rows.params[labelled][:, 3:5].copy(),
        positive_weights=weights,
        scale_config=config.scale,
        foreground_config=config.foreground,
        size_percentiles=(config.opening_percentiles, config.jaw_percentiles),
    )


def training_stages(config: TrainingConfig) -> list[str]:
    """The stages :func:`train_model` goes through, in order, as it reports them to ``on_stage``."""
    rounds = [f"search round {k}" for k in range(1, config.search_rounds + 1)]
    return ["features", *rounds, *(["ranking study"] if config.ranking_folds >= 2 else [])]


def train_model(
    samples: Sequence[GraspSample],
    config: TrainingConfig,
    *,
    progress: bool = False,
    on_stage: Callable[[str], None] | None = None,
) -> tuple[GraspModel, LabelledFeatures]:
    """The whole recipe on labelled samples: mined examples → model, then ``search_rounds`` times: the model's
    own first-step candidates on every training image (labelled by the metric) join the examples and the model
    is refitted — so the forest learns to rank the population the search hands it. The candidates come from the
    first step alone (:meth:`GraspDetector.candidates`), so every model before the last is search-only: its forest
    and feature selection would change no row. Everything happens on the samples at the canonical scale
    (:func:`training_frames`). ``on_stage`` hears each of :func:`training_stages` as it starts."""
    report = on_stage or (lambda _stage: None)
    report("features")
    samples, rescaled = training_frames(samples, config)
    # Each frame's foreground once for every round (the context features' mask and the search's object).
    foregrounds = ForegroundMemo(config.foreground)
    rows = training_rows(
        samples,
        seed=config.seed,
        config=config.examples,
        mirror=config.mirror,
        mirror_trials=config.mirror_trials,
        feature_set_name=config.feature_set,
        progress=progress,
        rescaled=rescaled,
        foreground=config.foreground,
        foregrounds=foregrounds,
    )
    model = fit_model(rows, config, search_only=config.search_rounds > 0)
    for round_index in range(config.search_rounds):
        report(f"search round {round_index + 1}")
        detector = GraspDetector(model, training_detector_config(config, "search rounds"))
        del rows  # the model is fitted: the new round's rows may reuse the old ones' memory

        def search_candidates(
            sample: GraspSample, found: Foreground | None, detector: GraspDetector = detector
        ) -> NDArray[np.float64]:
            try:
                return detector.candidates(sample.frame, foreground=found).params
            except NoObjectFound:
                return np.zeros((0, 5))

        rows = training_rows(
            samples,
            seed=config.seed,
            config=config.examples,
            mirror=config.mirror,
            mirror_trials=config.mirror_trials,
            candidate_source=search_candidates,
            feature_set_name=config.feature_set,
            progress=progress,
            rescaled=rescaled,
            foreground=config.foreground,
            foregrounds=foregrounds,
        )
        model = fit_model(rows, config, search_only=round_index < config.search_rounds - 1)
        logger.info(
            "search round %d: %d rows, %d from the search",
            round_index + 1,
            len(rows.labels),
            int((rows.kinds == "search").sum()),
        )
    originals = [sample for sample, copy in zip(samples, rescaled, strict=True) if not copy]
    if config.ranking_folds >= 2:
        report("ranking study")
    return choose_and_calibrate(model, rows, originals, config), rows


def training_detector_config(
    config: TrainingConfig, stage: Literal["search rounds", "ranking study"]
) -> DetectorConfig:
    """The detector settings training searches with at ``stage``: detection's, but for the first step's
    per-opening quota, which follows ``config.search_per_opening`` (the search rounds) or
    ``config.ranking_per_opening`` (the ranking study, which ranks by the forest alone: weight 0)."""
    if stage == "search rounds":
        return DetectorConfig(search=SearchConfig(per_opening=config.search_per_opening))
    return DetectorConfig(search=SearchConfig(per_opening=config.ranking_per_opening), first_step_weight=0.0)


def choose_and_calibrate(
    model: GraspModel, rows: LabelledFeatures, samples: Sequence[GraspSample], config: TrainingConfig
) -> GraspModel:
    """The model with its ranking weight and calibration set from the out-of-fold study of ``samples`` and their
    ``rows`` (:mod:`app.training.ranking_oof`), or with the configured weight when the study is off or cannot
    run."""
    fixed = config.first_step_weight
    choice = None
    if config.ranking_folds >= 2:
        choice = choose_ranking(
            rows, samples, config, config.ranking_folds, fixed_weight=fixed, columns=model.selected_columns
        )
    if choice is None:
        model.first_step_weight = 0.075 if fixed is None else fixed
        return model
    model.first_step_weight = choice.first_step_weight
    model.calibration = choice.calibration
    model.geometric_ranker = choice.geometric_ranker
    model.ranking_study = choice.summary()
    return model


def selected_per_group(model: GraspModel) -> dict[str, int]:
    """How many selected features each report group keeps."""
    groups = feature_groups(feature_set(model.feature_set_name).names)
    chosen = set(model.selected_columns.tolist())
    return {group: int(sum(i in chosen for i in indices)) for group, indices in groups.items()}
