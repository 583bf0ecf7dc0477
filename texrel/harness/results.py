"""Typed results of the paper's experiments (§IV) and the paper's own figures.

:func:`texrel.harness.experiment.run` returns an :class:`ExperimentResults`;
:mod:`texrel.harness.report` and :mod:`texrel.harness.figures` read it by
attribute, and the report writes it as ``results.json``
(:meth:`ExperimentResults.to_json`). :data:`PAPER` holds
the figures the paper reports, which the report sets beside ours.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from texrel.errors import TexrelError

__all__ = [
    "PAPER",
    "Best",
    "Candidate",
    "CurvePoint",
    "ExperimentResults",
    "LeastRecognised",
    "NotMeasured",
    "Paired",
    "Plan",
    "ProtocolResult",
    "ProtocolRun",
    "Row",
    "SweepRow",
    "Validation",
]

# the paper's figures (§IV), in percent or points
PAPER = {
    "combined": 94.0,
    "shape": 81.0,
    "colour": 74.0,
    "random_light_20": 96.0,
    "one_sample": 60.0,
    "five_samples": 90.0,
    "three_vs_one_views": 17.0,
    "three_vs_two_views": 5.0,
    "kinect_vs_stereo": 26.0,
    "top_k": 99.76,
}


@dataclass(frozen=True)
class Plan:
    """How much to run: objects (None = all), samples per object for
    training and testing, seeds per held-out preset for headline figures
    and for sweeps, the sweep points and the learning-curve sizes.

    ``colour_bins`` and ``shape_bins`` list the bins per dimension that the
    Fig. 9 and Fig. 12 sweeps run for 1D, 2D and 3D histograms (each list's
    least common multiple is counted once and summed down to the others);
    ``colour_sigmas`` and ``shape_sigmas`` the σ values of the filtering
    studies (§IV-C)."""

    objects: int | None = None
    train_per_object: int = 20
    test_per_object: int = 10
    seeds: int = 5
    sweep_seeds: int = 1
    colour_bins: tuple[tuple[int, ...], ...] = (
        (2, 4, 6, 10, 15, 20, 30, 60),
        (2, 3, 4, 6, 8, 12, 24),
        (2, 3, 4, 6, 8, 12),
    )
    shape_bins: tuple[tuple[int, ...], ...] = (
        (4, 5, 10, 20, 25, 50, 100),
        (3, 4, 6, 8, 12, 24),
        (2, 3, 4, 6, 8, 12),
    )
    colour_sigmas: tuple[float, ...] = (0.0, 0.5, 1.0, 2.0)
    shape_sigmas: tuple[float, ...] = (0.0, 0.25, 0.5, 1.0)
    curve: tuple[int, ...] = tuple(range(1, 21))
    curve_splits: int = 5  # learning curves: train/test splits x forest seeds runs per point
    curve_seeds: int = 3

    def __post_init__(self):
        counts = ("train_per_object", "test_per_object", "seeds", "sweep_seeds", "curve_splits")
        for name in (*counts, "curve_seeds"):
            if getattr(self, name) < 1:
                raise TexrelError(f"plan: {name} must be at least 1, got {getattr(self, name)}")
        if self.objects is not None and self.objects < 1:
            raise TexrelError(f"plan: objects must be at least 1, got {self.objects}")
        for name in ("colour_bins", "shape_bins"):
            lists = getattr(self, name)
            if len(lists) != 3 or not all(b and min(b) >= 2 for b in lists):
                raise TexrelError(f"plan: {name} needs three non-empty lists of bins >= 2")
        for name in ("colour_sigmas", "shape_sigmas", "curve"):
            values = getattr(self, name)
            if not values or min(values) < (1 if name == "curve" else 0):
                raise TexrelError(f"plan: {name} must be non-empty and not negative, got {values}")

    @staticmethod
    def quick() -> Plan:
        """A small plan for tests and the demo."""
        return Plan(
            objects=6,
            train_per_object=4,
            test_per_object=2,
            seeds=2,
            sweep_seeds=1,
            colour_bins=((5, 10), (6,), (4,)),
            shape_bins=((10, 20), (12,), (8,)),
            colour_sigmas=(0.0, 1.0),
            shape_sigmas=(0.0, 0.5),
            curve=(1, 2, 4),
            curve_splits=2,
            curve_seeds=1,
        )


@dataclass(frozen=True)
class ProtocolRun:
    """One forest of the §IV-B protocol: trained on the other presets, tested
    on ``held_out``, grown with ``seed``; its ``accuracy`` (trace mean), and
    how many training and test samples had no object (left out of training,
    wrong answers in the test)."""

    held_out: str
    seed: int
    accuracy: float
    test_samples: int
    train_no_object: int
    test_no_object: int


@dataclass(frozen=True)
class ProtocolResult:
    """The §IV-B protocol for one configuration: mean ± std accuracy over
    held-out presets × seeds, each run, the mean top-k accuracy, the
    confusion pooled over the runs (rows: true ``labels``; label 0 is "no
    object found") and the distinct test samples, and training and test
    samples without an object."""

    settings: dict
    forest_depth: int
    min_samples_split: int
    mean: float
    std: float
    runs: list[ProtocolRun]
    top_k: float
    labels: list[int]
    confusion: list[list[int]]
    test_samples: int
    train_no_object: int
    test_no_object: int

    def by_preset(self) -> dict[str, float]:
        """Mean accuracy per held-out preset."""
        out: dict[str, list[float]] = {}
        for r in self.runs:
            out.setdefault(r.held_out, []).append(r.accuracy)
        return {k: float(np.mean(v)) for k, v in out.items()}


@dataclass(frozen=True)
class Row:
    """One configuration's figure, as a program checks it: its ``key``
    (``paper``, ``combined``, ``shape``, ``colour``, ``stereo``, ...), where it
    ``departures`` from the paper's configuration (empty for the paper's
    own), its settings, the protocol and its ``runs``, mean ± std accuracy,
    the distinct test samples (``n_test``), how many of them and of the
    distinct training samples had no object, the ``ceiling`` of the cues
    its signature sees (:func:`texrel.harness.cues.ceiling`), the paper's figure
    (percent) for it, and the groups of objects sharing every cue it sees
    whose recalls sum above one (``told_apart``, :func:`texrel.harness.cues.told_apart`)."""

    key: str
    name: str
    departures: list[str]
    signature: str
    forest_depth: int
    min_samples_split: int
    calibration: str | None
    sensor: str
    views: list[str]
    protocol: str
    runs: int
    mean: float
    std: float
    n_test: int
    n_no_object: int
    n_train_no_object: int
    ceiling: float
    paper: float | None
    told_apart: list[dict] = field(default_factory=list)


@dataclass(frozen=True)
class NotMeasured:
    """A configuration the dataset cannot measure: its ``key`` and ``name``
    (as a :class:`Row` would give them), ``why`` and the paper's figure
    (percent) for it; e.g. the stereo row on a dataset without stereo images."""

    key: str
    name: str
    why: str
    paper: float | None


@dataclass(frozen=True)
class SweepRow:
    """One point of a §IV-C study: the ``figure`` it belongs to (``fig09``
    to ``fig12``, or ``colour_sigma``, ``shape_sigma`` and
    ``shape_dimensionality``, which the paper reports in its text only),
    the relation set by the paper's name, each histogram's bins per
    dimension as run, σ, whether colours were calibrated, and mean ± std
    accuracy over ``runs``."""

    figure: str
    set: str
    bins: list[int]
    sigma: float
    calibrate: bool
    mean: float
    std: float
    runs: int


@dataclass(frozen=True)
class Best:
    """What the studies chose, on the runs they report (as the paper chose
    its Fig. 13 configuration): the bins of each cue and dimensionality
    (``colour 1D`` ...), the colour and shape σ, the best colour and shape
    points and the combined spec built from them."""

    bins: dict[str, int]
    colour_sigma: float
    shape_sigma: float
    colour: SweepRow
    shape: SweepRow
    combined_spec: dict


@dataclass(frozen=True)
class CurvePoint:
    """One point of a learning curve: mean ± std accuracy over its runs (the
    same splits and seeds for every view count, so curves pair run by run)
    and each run's accuracy and top-k accuracy."""

    mean: float
    std: float
    runs: list[float]
    top_k: list[float]


@dataclass(frozen=True)
class Paired:
    """A paired comparison over the same runs: the mean ± std of the
    per-run differences (points), and in how many runs the first was better."""

    mean: float
    std: float
    better: int
    runs: int


@dataclass(frozen=True)
class LeastRecognised:
    """§IV-F, from the §IV-D runs with every view and the most training
    samples: an object's accuracy, what it is taken for (obj_id, share) and
    one of its samples (scene, image)."""

    obj_id: int
    accuracy: float
    confused_with: list[tuple[int, float]]
    sample: tuple[int, int] | None


@dataclass(frozen=True)
class Candidate:
    """One configuration the validation compared: its signature preset,
    forest depth and calibration (None: raw colours), mean ± std accuracy
    over ``runs`` and the validation samples without an object."""

    signature: str
    forest_depth: int
    calibration: str | None
    mean: float
    std: float
    runs: int
    n_no_object: int


@dataclass(frozen=True)
class Validation:
    """How the project's defaults were chosen: on the dataset ``dataset``
    (:meth:`~texrel.dataset.BopDataset.identity` ``identity``, generated with ``seed``),
    under ``protocol`` with the training and test samples per object it
    had and ``seeds`` forests per held-out preset, among ``candidates``;
    ``chosen`` scored best, and ``defaults`` are the values the package
    held when it ran (see :meth:`agrees` for today's)."""

    dataset: str
    identity: str
    seed: int | None
    samples: int
    objects: int
    protocol: str
    train_per_object: int
    test_per_object: int
    seeds: int
    candidates: list[Candidate]
    chosen: Candidate
    defaults: dict

    def to_json(self) -> dict:
        """JSON-ready (``validation.json``)."""
        return asdict(self)

    @staticmethod
    def from_json(data: dict) -> Validation:
        """The inverse of :meth:`to_json`."""
        data = dict(data)
        data["candidates"] = [Candidate(**c) for c in data["candidates"]]
        data["chosen"] = Candidate(**data["chosen"])
        return Validation(**data)

    def agrees(self, defaults: dict) -> bool:
        """Whether the chosen candidate is ``defaults`` (``signature``,
        ``forest_depth``, ``calibration``), e.g. the package's today."""
        c = self.chosen
        return defaults == {
            "signature": c.signature,
            "forest_depth": c.forest_depth,
            "calibration": c.calibration,
        }


@dataclass(frozen=True)
class ExperimentResults:
    """Every figure of §IV. ``protocol`` is the paper configuration's
    §IV-B result in full (runs, confusion); ``learning_curves`` maps the number of views to
    {training samples per object: CurvePoint}; ``views_over`` compares all
    views with fewer at the curves' largest size, run by run (key ``"3-1"``:
    three views over one); ``top_k`` is the top-k accuracy at 0.25 under
    §IV-D (all views, the largest training size), as the paper reports it;
    ``sweep_config`` the forest and calibration of the §IV-C studies
    (``sweeps``) and what their choice (``best``) was made on;
    ``validation`` how the defaults were chosen, on another dataset (None
    when not given); ``seconds`` each stage's wall time; ``not_measured``
    the configurations the dataset could not measure (e.g. stereo without
    stereo images)."""

    rows: list[Row]
    plan: Plan
    samples: int
    objects: int
    protocol: ProtocolResult
    calibration_by_held_out: dict[str, dict[str, float]]
    sweep_config: dict
    sweeps: list[SweepRow]
    best: Best
    learning_curves: dict[str, dict[str, CurvePoint]]
    views_over: dict[str, Paired]
    least_recognised: list[LeastRecognised]
    top_k: float
    validation: Validation | None
    features_computed: int
    seconds: dict[str, float]
    not_measured: list[NotMeasured] = field(default_factory=list)

    def row(self, key: str) -> Row | None:
        """The row of configuration ``key`` (None when it was not run, e.g. stereo)."""
        return next((r for r in self.rows if r.key == key), None)

    def to_json(self) -> dict:
        """The results as JSON-ready nested dicts and lists (``results.json``)."""
        return asdict(self)
