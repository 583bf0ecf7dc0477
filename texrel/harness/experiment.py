"""The paper's experiments (§IV) on a generated dataset.

- §IV-B protocol: train on two lighting presets (20 samples per object),
  test on the third (10), each preset held out in turn, several seeded
  forests each; accuracy is the trace mean of the row-normalised confusion.
  The first row is the paper's configuration (its signature, a forest of
  depth 10, eqs. 1, 2); every other row names where it departs from it,
  and carries the ceiling of the cues its signature sees
  (:mod:`texrel.harness.cues`).
- §IV-C: the studies of Figs. 9–12 with the paper's forest and calibration
  (see :func:`_studies`); like the paper, they choose their bins, σ and
  arrangements on the runs they report, and the row built from their
  choice says so.
- §IV-D: learning curves in the paper's configuration, 1…20 training
  samples per object drawn across all presets (10 test), with the first
  1, 2, ... of the dataset's RGBD sensors (each subset segmented, fused and
  described alone), over splits × forest seeds; top-k at 0.25 there.
- §IV-E: Kinect vs stereo in the paper's configuration (when the dataset
  has stereo pairs).
- §IV-F: the least recognised objects, their confusions.

The project's defaults (signature with HSV, forest depth, calibration
method) are chosen by :func:`validate` on another dataset; :func:`run`
carries that validation into its results after checking that it saw none
of the reported samples.

Every figure's numbers go to ``results.json``; :mod:`texrel.harness.report` draws
the plots and writes ``report.md``. ``quick`` runs the same code on a small
subset (fewer objects, samples, sweep points and seeds).
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from texrel.classifier import TexletForest
from texrel.dataset import BopDataset
from texrel.defaults import CALIBRATION, FOREST_MAX_DEPTH, FOREST_MIN_SPLIT, FOREST_PAPER_DEPTH
from texrel.errors import TexrelError
from texrel.features import DEFAULT, PRESETS, FeatureSpec, HistogramSpec
from texrel.front_end import Settings
from texrel.harness.cues import ceiling, cue_groups, cue_keys, cues, seen_colours, told_apart
from texrel.harness.features_cache import FeatureCache
from texrel.harness.results import (
    PAPER,
    Best,
    Candidate,
    CurvePoint,
    ExperimentResults,
    LeastRecognised,
    Paired,
    Plan,
    ProtocolResult,
    ProtocolRun,
    Row,
    SweepRow,
    Validation,
)
from texrel.recognize import Model
from texrel.relations import COLOUR_RELATIONS
from texrel.training import evaluate

__all__ = [
    "CONFIGURATIONS",
    "PAPER_SETTINGS",
    "check_disjoint",
    "departures",
    "learning_split",
    "paired",
    "protocol_row",
    "protocol_splits",
    "run",
    "run_rows",
    "validate",
    "view_subsets",
]


def _index(dataset: BopDataset, objects: int | None) -> list[tuple[int, int, int, str]]:
    """(scene_id, im_id, obj_id, lighting) of every single-object image."""
    rows = []
    for scene_id in dataset.scene_ids()[:objects]:
        for im_id in dataset.image_ids(scene_id):
            obj_ids = dataset.obj_ids(scene_id, im_id)
            if len(obj_ids) != 1:
                raise TexrelError(f"scene {scene_id} image {im_id}: not a single-object sample")
            rows.append((scene_id, im_id, obj_ids[0], dataset.read_lighting(scene_id, im_id)))
    if not rows:
        raise TexrelError(f"{dataset.folder}: no samples")
    presets = sorted({r[3] for r in rows})
    if len(presets) < 2:
        raise TexrelError(
            f"{dataset.folder}: the protocol needs two lighting presets, got {presets}"
        )
    return rows


def protocol_splits(index, train_per_object: int, test_per_object: int, seed: int = 0):
    """§IV-B: for each preset, (held-out preset, train rows, test rows).

    Train rows: up to ``train_per_object`` images per object under the other
    presets; test rows: up to ``test_per_object`` under the held-out one.
    Rows are positions in ``index``.
    """
    presets = sorted({r[3] for r in index})
    rng = np.random.default_rng(seed)
    out = []
    for held in presets:
        train, test = [], []
        for obj in sorted({r[2] for r in index}):
            mine = [k for k, r in enumerate(index) if r[2] == obj]
            other = [k for k in mine if index[k][3] != held]
            same = [k for k in mine if index[k][3] == held]
            train += sorted(rng.permutation(other)[:train_per_object].tolist())
            test += sorted(rng.permutation(same)[:test_per_object].tolist())
        out.append((held, train, test))
    return out


def learning_split(index, sizes, test_per_object: int, seed: int = 0):
    """§IV-D: per object, ``test_per_object`` test images and nested training
    sets of each size in ``sizes``, drawn across all presets.

    Returns
    -------
    (test rows, {size: train rows})
    """
    rng = np.random.default_rng(seed)
    test, train = [], {n: [] for n in sizes}
    for obj in sorted({r[2] for r in index}):
        mine = rng.permutation([k for k, r in enumerate(index) if r[2] == obj]).tolist()
        test += mine[:test_per_object]
        rest = mine[test_per_object:]
        for n in sizes:
            train[n] += rest[:n]
    return sorted(test), {n: sorted(v) for n, v in train.items()}


_THREADS = 2  # tree-growing threads per forest


def _fit_score(
    X, y, train, test, seed: int, settings: Settings, depth: int = FOREST_MAX_DEPTH
) -> dict:
    """Train on the ``train`` rows where an object was found, score every
    ``test`` row (one without an object is a wrong answer); the scores of
    :func:`texrel.training.evaluate` plus ``train_no_object``."""
    ok_train = [k for k in train if not np.isnan(X[k]).any()]
    if not ok_train:
        raise TexrelError(f"{settings.sensor}: no training sample with an object")
    forest = TexletForest(
        random_state=seed, max_depth=depth, min_samples_split=FOREST_MIN_SPLIT, n_jobs=_THREADS
    )
    forest.fit(X[ok_train], y[ok_train])
    scores = evaluate(Model.from_forest(settings, forest), X[test], y[test])
    return {**scores, "train_no_object": len(train) - len(ok_train)}


def _pooled(scores) -> tuple[list[int], list[list[int]]]:
    """The confusion summed over runs by label (``NO_OBJECT`` included):
    (labels, confusion), rows true labels."""
    pooled: dict = {}
    for s in scores:
        for i, t in enumerate(s["labels"]):
            for j, p in enumerate(s["labels"]):
                pooled[t, p] = pooled.get((t, p), 0) + s["confusion"][i][j]
    labels = sorted({t for t, _ in pooled} | {p for _, p in pooled})
    return labels, [[pooled.get((t, p), 0) for p in labels] for t in labels]


def _protocol(
    cache,
    index,
    settings: Settings,
    plan: Plan,
    seeds: int,
    bases=None,
    depth: int = FOREST_MAX_DEPTH,
) -> ProtocolResult:
    """Mean ± std accuracy over held-out presets × seeds (forests of ``depth``),
    the confusion pooled over every run (by label, ``NO_OBJECT`` included),
    and the distinct samples without an object."""
    ids = [(r[0], r[1]) for r in index]
    y = np.array([r[2] for r in index])
    X = cache.signatures(ids, settings, bases)
    runs, topk, scores, used = [], [], [], {"train": set(), "test": set()}
    for held, train, test in protocol_splits(index, plan.train_per_object, plan.test_per_object):
        used["train"] |= set(train)
        used["test"] |= set(test)
        for seed in range(seeds):
            s = _fit_score(X, y, train, test, seed, settings, depth)
            runs.append(
                ProtocolRun(
                    held, seed, s["accuracy"], len(test), s["train_no_object"], s["no_object"]
                )
            )
            topk.append(s["top_k_accuracy"])
            scores.append(s)
    labels, confusion = _pooled(scores)
    missing = np.isnan(X).any(axis=1)
    acc = np.array([r.accuracy for r in runs])
    return ProtocolResult(
        settings=settings.to_dict(),
        forest_depth=depth,
        min_samples_split=FOREST_MIN_SPLIT,
        mean=float(acc.mean()),
        std=float(acc.std()),
        runs=runs,
        top_k=float(np.mean(topk)),
        labels=labels,
        confusion=confusion,
        test_samples=len(used["test"]),
        train_no_object=int(missing[sorted(used["train"])].sum()),
        test_no_object=int(missing[sorted(used["test"])].sum()),
    )


# the relation sets of §IV-C by the paper's names (Figs. 9, 10, 12)
LAB = {
    "a": ("a",),
    "b": ("b",),
    "L": ("L",),
    "a-b": ("a", "b"),
    "a-L": ("a", "L"),
    "b-L": ("b", "L"),
    "a-b-L": ("a", "b", "L"),
}
HSV = {
    "Hue": ("H",),
    "Saturation": ("S",),
    "Value": ("V",),
    "Hue-Saturation": ("H", "S"),
    "Hue-Value": ("H", "V"),
    "Saturation-Value": ("S", "V"),
    "Hue-Saturation-Value": ("H", "S", "V"),
}
SHAPE = {
    "Angle": ("angle",),
    "Distance": ("distance",),
    "NormalDistance": ("normal_distance",),
    "Angle-Distance": ("angle", "distance"),
    "Angle-NormalDistance": ("angle", "normal_distance"),
    "Distance-NormalDistance": ("distance", "normal_distance"),
    "Angle-Distance-NormalDistance": ("angle", "distance", "normal_distance"),
}
# Fig. 11 and its shape counterpart (§IV-C text): three relations arranged
# as 1D, 2D or 3D histograms
COLOUR_ARRANGEMENTS = {
    "a+b+L": ("a", "b", "L"),
    "a-b+a-L": ("a-b", "a-L"),
    "a-L+b-L": ("a-L", "b-L"),
    "a-b+b-L": ("a-b", "b-L"),
    "a-b-L": ("a-b-L",),
}
SHAPE_ARRANGEMENTS = {
    "Angle+Distance+NormalDistance": ("Angle", "Distance", "NormalDistance"),
    "Angle-Distance": ("Angle-Distance",),
    "Angle-NormalDistance": ("Angle-NormalDistance",),
    "Distance-NormalDistance": ("Distance-NormalDistance",),
    "Angle-Distance+Angle-NormalDistance": ("Angle-Distance", "Angle-NormalDistance"),
    "Angle-Distance-NormalDistance": ("Angle-Distance-NormalDistance",),
}
SWEEP_CONFIG = {
    "forest_depth": FOREST_PAPER_DEPTH,
    "min_samples_split": FOREST_MIN_SPLIT,
    "calibration": "paper",
    "chosen_on": "the runs they report, as the paper chose its configuration (§IV-C)",
}


def _mean(rows) -> float:
    return float(np.mean([r.mean for r in rows]))


def _arranged(row: SweepRow, arrangements: dict, sets: dict) -> tuple[HistogramSpec, ...]:
    """The histograms of an arrangement's study point."""
    members = arrangements[row.set]
    return tuple(
        HistogramSpec(sets[m], b, row.sigma) for m, b in zip(members, row.bins, strict=True)
    )


def _studies(cache, index, plan: Plan, bases) -> tuple[list[SweepRow], Best]:
    """§IV-C as the paper ran it, with its forest and calibration (eqs. 1, 2):

    - Fig. 9 / Fig. 12: each CIELAB / shape relation set over the plan's
      bins per dimension (σ = 1 / 0.5); a dimensionality's bins are those
      with the best mean over its sets;
    - filtering: every set at those bins over the plan's σ values; the σ of
      the best mean over the sets;
    - Fig. 10: CIELAB and HSV sets at those bins and σ, with and without
      calibration;
    - Fig. 11 and shape dimensionality: the arrangements, unfiltered and
      filtered (colour with and without calibration).

    Returns the study points and what they chose (with the combined spec of
    the best colour and the best shape arrangement).
    """
    rows, done = [], {}

    def point(figure, name, hists, calibrate=True) -> SweepRow:
        hists = tuple(hists)
        key = (calibrate, hists)
        if key not in done:
            settings = replace(PAPER_SETTINGS, calibrate=calibrate, spec=FeatureSpec(name, hists))
            done[key] = _protocol(
                cache, index, settings, plan, plan.sweep_seeds, bases, FOREST_PAPER_DEPTH
            )
        r = done[key]
        bins = [h.bins for h in hists]
        row = SweepRow(figure, name, bins, hists[0].sigma, calibrate, r.mean, r.std, len(r.runs))
        rows.append(row)
        return row

    def by_dimension(figure, sets, bin_lists, sigma) -> dict[int, int]:
        best = {}
        for dim, choices in enumerate(bin_lists, 1):
            names = [n for n, rel in sets.items() if len(rel) == dim]
            means = {
                b: _mean(point(figure, n, [HistogramSpec(sets[n], b, sigma)]) for n in names)
                for b in choices
            }
            best[dim] = max(means, key=means.get)
        return best

    colour_bins = by_dimension("fig09", LAB, plan.colour_bins, 1.0)
    shape_bins = by_dimension("fig12", SHAPE, plan.shape_bins, 0.5)

    def hist(sets, bins, name, sigma) -> HistogramSpec:
        return HistogramSpec(sets[name], bins[len(sets[name])], sigma)

    def filtering(figure, sets, bins, sigmas) -> float:
        means = {s: _mean(point(figure, n, [hist(sets, bins, n, s)]) for n in sets) for s in sigmas}
        return max(means, key=means.get)

    colour_sigma = filtering("colour_sigma", LAB, colour_bins, plan.colour_sigmas)
    shape_sigma = filtering("shape_sigma", SHAPE, shape_bins, plan.shape_sigmas)
    for calibrate in (True, False):
        for name in (*LAB, *HSV):
            sets = LAB if name in LAB else HSV
            point("fig10", name, [hist(sets, colour_bins, name, colour_sigma)], calibrate)

    def arranged(figure, arrangements, sets, bins, sigma, calibrations) -> list[SweepRow]:
        return [
            point(figure, name, [hist(sets, bins, m, s) for m in members], calibrate)
            for name, members in arrangements.items()
            for s in dict.fromkeys((0.0, sigma))
            for calibrate in calibrations
        ]

    colour = arranged("fig11", COLOUR_ARRANGEMENTS, LAB, colour_bins, colour_sigma, (True, False))
    shape = arranged(
        "shape_dimensionality", SHAPE_ARRANGEMENTS, SHAPE, shape_bins, shape_sigma, (True,)
    )
    best_colour = max((r for r in colour if r.calibrate), key=lambda r: r.mean)
    best_shape = max(shape, key=lambda r: r.mean)
    hists = _arranged(best_colour, COLOUR_ARRANGEMENTS, LAB)
    spec = FeatureSpec(
        "best of the studies", hists + _arranged(best_shape, SHAPE_ARRANGEMENTS, SHAPE)
    )
    bins = {f"colour {d}D": b for d, b in colour_bins.items()}
    bins |= {f"shape {d}D": b for d, b in shape_bins.items()}
    return rows, Best(bins, colour_sigma, shape_sigma, best_colour, best_shape, spec.to_dict())


def validate(dataset: BopDataset, cache_folder, plan: Plan, jobs: int = 1, log=None) -> Validation:
    """Choose the defaults that depart from the paper on a validation
    dataset: every combination of the signature (the paper's, ``texrel``
    with HSV), forest depth and calibration (the paper's, linear, none)
    under the §IV-B protocol, with the plan's samples and seeds. The
    candidates are listed with the paper's values first, so that a tie keeps
    the paper's value.

    Run it on a dataset that shares no sample with the one the experiments
    report on (another generation seed); :func:`run` checks that.
    """
    with FeatureCache(cache_folder, dataset, jobs, log) as cache:
        index = _index(dataset, plan.objects)
        objects = len({r[2] for r in index})
        splits = protocol_splits(index, plan.train_per_object, plan.test_per_object)
        bases = _bases(plan)
        ids = [(r[0], r[1]) for r in index]
        rels = [(h.relations, bases[h.relations]) for h in DEFAULT.histograms]
        for calibration in VALIDATION_CALIBRATIONS:
            cache.counts(ids, "kinect", (), calibration, rels)
        candidates = []
        for name in VALIDATION_SIGNATURES:
            for calibration in VALIDATION_CALIBRATIONS:
                settings = Settings(
                    spec=PRESETS[name],
                    calibrate=calibration is not None,
                    calibration=calibration or CALIBRATION,
                )
                for depth in VALIDATION_DEPTHS:
                    r = _protocol(cache, index, settings, plan, plan.seeds, bases, depth)
                    scores = (r.mean, r.std, len(r.runs), r.test_no_object)
                    candidates.append(Candidate(name, depth, calibration, *scores))
                    if log:
                        what = f"{name}, depth {depth}, calibration {calibration}"
                        log(f"validation, {what}: {100 * r.mean:.1f} ± {100 * r.std:.1f} %")
    return Validation(
        dataset=str(dataset.root),
        identity=dataset.identity(),
        seed=dataset.seed(),
        samples=len(index),
        objects=objects,
        protocol=PROTOCOL,
        # what the dataset held of what the plan asked
        train_per_object=min(len(train) for _, train, _ in splits) // objects,
        test_per_object=min(len(test) for _, _, test in splits) // objects,
        seeds=plan.seeds,
        candidates=candidates,
        chosen=max(candidates, key=lambda c: c.mean),
        defaults=DEFAULTS,
    )


def check_disjoint(validation: Validation, dataset: BopDataset) -> None:
    """Raise when ``validation`` ran on ``dataset`` or on a dataset generated
    with the same seed (the same samples)."""
    seed = dataset.seed()
    if validation.identity == dataset.identity() or (seed is not None and seed == validation.seed):
        raise TexrelError(
            f"the validation ran on {validation.dataset} (seed {validation.seed}), which shares "
            f"its samples with {dataset.root} (seed {seed}): validate on another seed"
        )


def view_subsets(dataset: BopDataset) -> list[tuple[str, ...]]:
    """The views of the §IV-D ablation: the first 1, 2, ... RGBD sensors in
    name order, the last entry (all of them) written as ``()``."""
    names = dataset.rgbd_sensors()
    return [tuple(names[:n]) for n in range(1, len(names))] + [()]


def _curves(cache, index, plan: Plan, bases, subsets) -> tuple[dict, tuple]:
    """Fig. 14: accuracy against training samples per object for 1, 2, ...
    views in the paper's configuration, over ``curve_splits`` splits ×
    ``curve_seeds`` forest seeds; and the confusion pooled over the runs
    with every view and the most samples (§IV-F reads it)."""
    splits = [
        learning_split(index, plan.curve, plan.test_per_object, s) for s in range(plan.curve_splits)
    ]
    ids = [(r[0], r[1]) for r in index]
    y = np.array([r[2] for r in index])
    out = {}
    for count, views in enumerate(subsets, 1):
        settings = replace(PAPER_SETTINGS, views=views)
        X = cache.signatures(ids, settings, bases)
        out[str(count)] = {}
        for n in plan.curve:
            scores = [
                _fit_score(X, y, train[n], test, seed, settings, FOREST_PAPER_DEPTH)
                for test, train in splits
                for seed in range(plan.curve_seeds)
            ]
            acc = np.array([s["accuracy"] for s in scores])
            topk = [s["top_k_accuracy"] for s in scores]
            out[str(count)][str(n)] = CurvePoint(
                float(acc.mean()), float(acc.std()), acc.tolist(), topk
            )
            if count == len(subsets) and n == max(plan.curve):
                pooled = _pooled(scores)
    return out, pooled


def paired(a: CurvePoint, b: CurvePoint) -> Paired:
    """``a`` over ``b`` run by run (both over the same splits and seeds), in points."""
    diff = 100.0 * (np.array(a.runs) - np.array(b.runs))
    return Paired(float(diff.mean()), float(diff.std()), int((diff > 0).sum()), len(diff))


def _least(labels, confusion, index, count: int = 3) -> list[LeastRecognised]:
    """§IV-F: the least recognised objects and what they are taken for, from
    a pooled confusion (:func:`_pooled`)."""
    confusion = np.array(confusion, float)
    totals = confusion.sum(axis=1)
    recall = np.where(totals > 0, np.diag(confusion) / np.maximum(totals, 1), np.inf)
    out = []
    for k in np.argsort(recall, kind="stable")[:count]:
        row = confusion[k].copy()
        row[k] = 0
        taken = [
            (int(labels[j]), float(row[j] / totals[k])) for j in np.argsort(-row)[:3] if row[j] > 0
        ]
        sample = next((r for r in index if r[2] == labels[k]), None)
        out.append(
            LeastRecognised(int(labels[k]), float(recall[k]), taken, sample[:2] if sample else None)
        )
    return out


def run(
    dataset: BopDataset,
    cache_folder,
    plan: Plan,
    jobs: int = 1,
    log=None,
    validation: Validation | None = None,
) -> ExperimentResults:
    """Every experiment of §IV; returns the results (see the module docstring).

    ``validation`` (:func:`validate` on another dataset) is carried into the
    results, after a check that it did not see this dataset's samples.
    """
    if validation is not None:
        check_disjoint(validation, dataset)
    with FeatureCache(cache_folder, dataset, jobs, log) as cache:
        return _run(dataset, cache, plan, log, validation)


def _run(
    dataset: BopDataset, cache: FeatureCache, plan: Plan, log, validation: Validation | None
) -> ExperimentResults:
    t0 = time.perf_counter()
    index = _index(dataset, plan.objects)
    objects = sorted({r[2] for r in index})
    keys = cue_keys({k: dataset.model(k) for k in objects})
    colours = seen_colours(dataset, index, keys)
    timings = {}

    def timed(name, fn):
        t = time.perf_counter()
        value = fn()
        timings[name] = time.perf_counter() - t
        if log:
            log(f"{name}: {timings[name]:.0f} s")
        return value

    bases = _bases(plan)
    subsets = view_subsets(dataset)
    timed("features", lambda: _prefetch(cache, dataset, index, bases, subsets))

    keys_run = [k for k in CONFIGURATIONS if k != "stereo" or has_stereo(dataset)]
    done = {k: timed(k, lambda k=k: _configuration(cache, index, plan, bases, k)) for k in keys_run}
    sweeps, best = timed("studies", lambda: _studies(cache, index, plan, bases))
    best_spec = FeatureSpec.from_dict(best.combined_spec)
    best_combined = timed(
        "best",
        lambda: _protocol(
            cache,
            index,
            replace(PAPER_SETTINGS, spec=best_spec),
            plan,
            plan.seeds,
            bases,
            FOREST_PAPER_DEPTH,
        ),
    )
    curves, pooled = timed("curves", lambda: _curves(cache, index, plan, bases, subsets))
    every, largest = str(len(subsets)), str(max(plan.curve))
    views_over = {
        f"{every}-{k}": paired(curves[every][largest], curves[str(k)][largest])
        for k in range(1, len(subsets))
    }
    rows = [
        protocol_row(k, CONFIGURATIONS[k][0], done[k], CONFIGURATIONS[k][3], keys, colours)
        for k in done
    ]
    best_row = protocol_row(
        "best_combined",
        "best of the §IV-C studies",
        best_combined,
        PAPER["combined"],
        keys,
        colours,
    )
    rows.insert(list(done).index("shape"), best_row)
    return ExperimentResults(
        rows=rows,
        plan=plan,
        samples=len(index),
        objects=len(objects),
        protocol=done["paper"],
        calibration_by_held_out={
            "calibrated": done["colour"].by_preset(),
            "paper_calibration": done["colour_paper_calibration"].by_preset(),
            "uncalibrated": done["colour_uncalibrated"].by_preset(),
        },
        sweep_config=SWEEP_CONFIG,
        sweeps=sweeps,
        best=best,
        learning_curves=curves,
        views_over=views_over,
        least_recognised=_least(*pooled, index),
        top_k=float(np.mean(curves[every][largest].top_k)),
        validation=validation,
        features_computed=cache.computed,
        seconds={**timings, "total": time.perf_counter() - t0},
    )


def _configuration(cache, index, plan: Plan, bases, key: str) -> ProtocolResult:
    """The §IV-B protocol of configuration ``key`` of :data:`CONFIGURATIONS`."""
    _, settings, depth, _ = CONFIGURATIONS[key]
    return _protocol(cache, index, settings, plan, plan.seeds, bases, depth)


def run_rows(
    dataset: BopDataset, cache_folder, plan: Plan, keys, jobs: int = 1, log=None
) -> list[Row]:
    """Only the configurations ``keys`` (of :data:`CONFIGURATIONS`) under the
    §IV-B protocol, as :func:`run` reports them: for re-running, say, the
    colour rows after a change to colour, without the studies and curves.

    Parameters
    ----------
    dataset : BopDataset
        A single-object set of ``texrel generate``.
    cache_folder : path
        The feature cache (shared with :func:`run`).
    plan : Plan
        Runs, seeds and objects of the protocol.
    keys : sequence of str
        Configuration keys, in the order the rows are wanted.
    jobs : int
        Feature extraction processes.
    log : callable or None
        Receives progress lines.

    Returns
    -------
    list of Row
        One per key, in order.

    Raises
    ------
    TexrelError
        For an empty or unknown key, or stereo on a dataset without stereo pairs.
    """
    keys = list(dict.fromkeys(keys))
    unknown = [k for k in keys if k not in CONFIGURATIONS]
    if not keys or unknown:
        raise TexrelError(f"rows must be some of {list(CONFIGURATIONS)}, got {keys}")
    if "stereo" in keys and not has_stereo(dataset):
        raise TexrelError(f"{dataset.root}: no stereo pairs for the stereo row")
    index = _index(dataset, plan.objects)
    models = cue_keys({k: dataset.model(k) for k in sorted({r[2] for r in index})})
    colours = seen_colours(dataset, index, models)
    bases = _bases(plan)
    with FeatureCache(cache_folder, dataset, jobs, log) as cache:
        return [
            protocol_row(
                k,
                CONFIGURATIONS[k][0],
                _configuration(cache, index, plan, bases, k),
                CONFIGURATIONS[k][3],
                models,
                colours,
            )
            for k in keys
        ]


def _bases(plan: Plan) -> dict:
    """Per relation tuple, the least common multiple of every bin count the
    plan or a preset asks of it (the studies pick their bins as they run)."""
    out: dict = {}
    for bin_lists, sets in (
        (plan.colour_bins, (LAB, HSV)),
        (plan.shape_bins, (SHAPE,)),
    ):
        for rel in (r for s in sets for r in s.values()):
            out[rel] = math.lcm(*bin_lists[len(rel) - 1])
    for spec in PRESETS.values():
        for h in spec.histograms:
            out[h.relations] = math.lcm(out.get(h.relations, 1), h.bins)
    return out


# what the paper ran (§III-H, §IV-B, C): its signature, eqs. (1, 2), all Kinect views
PAPER_SETTINGS = Settings(spec=PRESETS["paper"], calibration="paper")
# the configurations of §IV-B's rows, by key: name, settings, forest depth, paper's figure
CONFIGURATIONS = {
    "paper": ("paper configuration", PAPER_SETTINGS, FOREST_PAPER_DEPTH, PAPER["combined"]),
    "combined": ("combined (default)", Settings(), FOREST_MAX_DEPTH, PAPER["combined"]),
    "paper_signature": (
        "combined, the paper's signature",
        Settings(spec=PRESETS["paper"]),
        FOREST_MAX_DEPTH,
        PAPER["combined"],
    ),
    "combined_paper": (
        "combined, the paper's signature and forest",
        Settings(spec=PRESETS["paper"]),
        FOREST_PAPER_DEPTH,
        PAPER["combined"],
    ),
    "shape": ("shape only", Settings(spec=PRESETS["shape"]), FOREST_MAX_DEPTH, PAPER["shape"]),
    "colour": ("colour only", Settings(spec=PRESETS["colour"]), FOREST_MAX_DEPTH, PAPER["colour"]),
    "colour_paper_calibration": (
        "colour only, the paper's calibration",
        Settings(spec=PRESETS["colour"], calibration="paper"),
        FOREST_MAX_DEPTH,
        PAPER["colour"],
    ),
    "colour_uncalibrated": (
        "colour only, uncalibrated",
        Settings(spec=PRESETS["colour"], calibrate=False),
        FOREST_MAX_DEPTH,
        PAPER["colour"],
    ),
    "stereo": (
        "stereo, the paper's configuration",
        replace(PAPER_SETTINGS, sensor="stereo"),
        FOREST_PAPER_DEPTH,
        PAPER["combined"] - PAPER["kinect_vs_stereo"],
    ),
}
PROTOCOL = "§IV-B: train on the other presets, test on the held-out one, each in turn"
# what `validate` compares (None: no calibration)
VALIDATION_SIGNATURES = ("paper", "texrel")
VALIDATION_CALIBRATIONS = ("paper", "linear", None)
VALIDATION_DEPTHS = (FOREST_PAPER_DEPTH, 20, 30)
DEFAULTS = {"signature": DEFAULT.name, "forest_depth": FOREST_MAX_DEPTH, "calibration": CALIBRATION}


def departures(result: ProtocolResult) -> list[str]:
    """Where a protocol result's configuration departs from the paper's."""
    s, paper = result.settings, PAPER_SETTINGS.to_dict()
    colour = "colour" in cues(h["relations"] for h in s["spec"]["histograms"])
    out = []
    if s["spec"] != paper["spec"]:
        out.append(f"signature {s['spec']['name']}")
    if result.forest_depth != FOREST_PAPER_DEPTH:
        out.append(f"forest depth {result.forest_depth}")
    if result.min_samples_split != FOREST_MIN_SPLIT:
        out.append(f"min samples split {result.min_samples_split}")
    if colour and not s["calibrate"]:
        out.append("no calibration")
    elif colour and s["calibration"] != paper["calibration"]:
        out.append(f"calibration {s['calibration']}")
    if s["sensor"] != paper["sensor"]:
        out.append(f"sensor {s['sensor']}")
    if s["views"]:
        out.append(f"views {','.join(s['views'])}")
    return out


def protocol_row(
    key: str,
    name: str,
    result: ProtocolResult,
    paper: float | None,
    keys: dict,
    colours: dict | None = None,
) -> Row:
    """One row of ``results.json``'s ``rows``: a configuration under the §IV-B
    protocol, with the ceiling of its cues over the objects ``keys`` holds
    (:func:`texrel.harness.cues.cue_keys`), colours as the camera saw them
    (:func:`texrel.harness.cues.seen_colours`) where given."""
    s = result.settings
    seen = cues(h["relations"] for h in s["spec"]["histograms"])
    return Row(
        key=key,
        name=name,
        departures=departures(result),
        signature=s["spec"]["name"],
        forest_depth=result.forest_depth,
        min_samples_split=result.min_samples_split,
        calibration=s["calibration"] if s["calibrate"] else None,
        sensor=s["sensor"],
        views=list(s["views"]),
        protocol=PROTOCOL,
        runs=len(result.runs),
        mean=result.mean,
        std=result.std,
        n_test=result.test_samples,
        n_no_object=result.test_no_object,
        n_train_no_object=result.train_no_object,
        ceiling=ceiling(keys, seen, keys["shape"], colours),
        paper=paper,
        told_apart=told_apart(
            result.labels, result.confusion, cue_groups(keys, seen, keys["shape"])
        ),
    )


def has_stereo(dataset: BopDataset) -> bool:
    """Whether the dataset's first scene has stereo pairs (§IV-E needs them)."""
    kinds = dataset.view_kinds(dataset.scene_ids()[0]).values()
    return "stereo-left" in kinds


def _prefetch(cache: FeatureCache, dataset: BopDataset, index, bases: dict, subsets) -> None:
    """Every histogram the experiments need at its base bins, one pass per
    (sensor, views, calibration) over the samples."""
    ids = [(r[0], r[1]) for r in index]

    def groups(*specs):
        rels = dict.fromkeys(h.relations for s in specs for h in s.histograms)
        return [(r, bases[r]) for r in rels]

    every = list(bases.items())
    colour = [(r, b) for r, b in every if COLOUR_RELATIONS & set(r)]
    cache.texlets_of_choices(ids, "kinect", [(), *subsets[:-1]])  # one read for every choice
    cache.counts(ids, "kinect", (), "paper", every)
    cache.counts(ids, "kinect", (), None, colour)
    cache.counts(ids, "kinect", (), CALIBRATION, groups(DEFAULT, PRESETS["colour"]))
    for views in subsets[:-1]:
        cache.counts(ids, "kinect", views, "paper", groups(PAPER_SETTINGS.spec))
    if has_stereo(dataset):
        cache.counts(ids, "stereo", (), "paper", groups(PAPER_SETTINGS.spec))
