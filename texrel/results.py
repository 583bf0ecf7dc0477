"""Typed results of the paper's experiments (§IV) and the paper's own figures.

:func:`texrel.experiment.run` returns an :class:`ExperimentResults`;
:mod:`texrel.report` reads it by attribute and writes it as
``results.json`` (:meth:`ExperimentResults.to_json`). :data:`PAPER` holds
the figures the paper reports, which the report sets beside ours.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

__all__ = [
    "PAPER",
    "Best",
    "CurvePoint",
    "ExperimentResults",
    "LeastRecognised",
    "Paired",
    "Plan",
    "ProtocolResult",
    "ProtocolRun",
    "Row",
    "SweepRow",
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
    and for sweeps, the sweep points and the learning-curve sizes."""

    objects: int | None = None
    train_per_object: int = 20
    test_per_object: int = 10
    seeds: int = 5
    sweep_seeds: int = 1
    bins: tuple[int, ...] = (5, 10, 20)  # nested: one pass at the finest serves all
    shape_bins: tuple[int, ...] = (6, 12, 24)
    sigmas: tuple[float, ...] = (0.0, 0.5, 1.0, 2.0)
    curve: tuple[int, ...] = tuple(range(1, 21))
    curve_splits: int = 5  # learning curves: train/test splits x forest seeds runs per point
    curve_seeds: int = 3

    @staticmethod
    def quick() -> Plan:
        """A small plan for tests and the demo."""
        return Plan(
            objects=6,
            train_per_object=4,
            test_per_object=2,
            seeds=2,
            sweep_seeds=1,
            bins=(5, 10),
            shape_bins=(6, 12),
            sigmas=(0.0, 1.0),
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
    distinct training samples had no object, and the paper's figure
    (percent) for it."""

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
    paper: float | None


@dataclass(frozen=True)
class SweepRow:
    """One point of a Fig. 9–12 sweep."""

    set: str
    axis: str
    value: float
    calibrate: bool
    mean: float
    std: float


@dataclass(frozen=True)
class Best:
    """The best colour and shape sweep points and the combined spec built from them."""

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
    """§IV-F: an object's accuracy, what it is taken for (obj_id, share) and
    one of its samples (scene, image)."""

    obj_id: int
    accuracy: float
    confused_with: list[tuple[int, float]]
    sample: tuple[int, int] | None


@dataclass(frozen=True)
class ExperimentResults:
    """Every figure of §IV. ``learning_curves`` maps the number of views to
    {training samples per object: CurvePoint}; ``views_over`` compares all
    views with fewer at the curves' largest size, run by run (key ``"3-1"``:
    three views over one); ``top_k`` is the top-k accuracy at 0.25 under
    §IV-D (all views, the largest training size), as the paper reports it;
    ``seconds`` each stage's wall time."""

    rows: list[Row]
    plan: Plan
    samples: int
    objects: int
    protocol: ProtocolResult
    calibration_by_held_out: dict[str, dict[str, float]]
    colour_sweep: list[SweepRow]
    shape_sweep: list[SweepRow]
    best: Best
    learning_curves: dict[str, dict[str, CurvePoint]]
    views_over: dict[str, Paired]
    least_recognised: list[LeastRecognised]
    top_k: float
    features_computed: int
    seconds: dict[str, float]

    def row(self, key: str) -> Row | None:
        """The row of configuration ``key`` (None when it was not run, e.g. stereo)."""
        return next((r for r in self.rows if r.key == key), None)

    def to_json(self) -> dict:
        """The results as JSON-ready nested dicts and lists (``results.json``)."""
        return asdict(self)
