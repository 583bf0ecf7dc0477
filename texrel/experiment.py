"""The paper's experiments (§IV) on a generated dataset.

- §IV-B protocol: train on two lighting presets (20 samples per object),
  test on the third (10), each preset held out in turn, several seeded
  forests each; accuracy is the trace mean of the row-normalised confusion.
  The combined signature is also run as the paper's (L, a, b without H, S,
  V), with our forest and with the paper's (depth 10).
- §IV-C: colour relations (L, a, b; H, S, V; 1D, 2D, 3D) over bins and σ,
  with and without calibration (and colour with the paper's eqs. 1, 2 next
  to the default linear-RGB calibration); shape relations (angle, distance, normal
  distance; 1D, 2D, 3D) over bins and σ; combined vs shape vs colour.
- §IV-D: learning curves, 1…20 training samples per object drawn across
  all presets (10 test), with the first 1, 2, ... of the dataset's RGBD
  sensors (each subset segmented, fused and described alone).
- §IV-E: Kinect vs stereo (when the dataset has stereo pairs).
- §IV-F: the least recognised objects, their confusions, top-k accuracy.

Every figure's numbers go to ``results.json``; :mod:`texrel.report` draws
the plots and writes ``report.md``. ``quick`` runs the same code on a small
subset (fewer objects, samples, sweep points and seeds).
"""

from __future__ import annotations

import math
import time

import numpy as np

from texrel.classifier import TexletForest
from texrel.dataset import BopDataset
from texrel.defaults import CALIBRATION, FOREST_MAX_DEPTH, FOREST_MIN_SPLIT, FOREST_PAPER_DEPTH
from texrel.errors import TexrelError
from texrel.features import DEFAULT, PRESETS, FeatureSpec, HistogramSpec
from texrel.features_cache import FeatureCache
from texrel.recognize import Model, Settings
from texrel.results import (
    PAPER,
    Best,
    CurvePoint,
    ExperimentResults,
    LeastRecognised,
    Paired,
    Plan,
    ProtocolResult,
    ProtocolRun,
    Row,
    SweepRow,
)
from texrel.training import evaluate

__all__ = [
    "PAPER_SETTINGS",
    "departures",
    "learning_split",
    "paired",
    "protocol_row",
    "protocol_splits",
    "run",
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
    runs, topk, pooled, used = [], [], {}, {"train": set(), "test": set()}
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
            for i, t in enumerate(s["labels"]):
                for j, p in enumerate(s["labels"]):
                    pooled[t, p] = pooled.get((t, p), 0) + s["confusion"][i][j]
    labels = sorted({t for t, _ in pooled} | {p for _, p in pooled})
    confusion = [[pooled.get((t, p), 0) for p in labels] for t in labels]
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


def _spec(name: str, histograms) -> FeatureSpec:
    return FeatureSpec(name, tuple(histograms))


def _colour_specs(plan: Plan) -> dict:
    """Fig. 9/10: colour relation sets over bins (σ = 1) and σ (10 bins)."""
    sets = {
        "Lab 1D": [("L",), ("a",), ("b",)],
        "HSV 1D": [("H",), ("S",), ("V",)],
        "ab 2D": [("a", "b")],
        "HS 2D": [("H", "S")],
        "Lab 3D": [("L", "a", "b")],
        "HSV 3D": [("H", "S", "V")],
    }
    out = {}
    for name, rels in sets.items():
        for b in plan.bins:
            bins = b if len(rels[0]) < 3 else max(2, b // 2)  # 3D histograms grow as bins^3
            out[(name, "bins", b)] = _spec(name, [HistogramSpec(r, bins, 1.0) for r in rels])
        for s in plan.sigmas:
            bins = 10 if len(rels[0]) < 3 else 5
            out[(name, "sigma", s)] = _spec(name, [HistogramSpec(r, bins, s) for r in rels])
    return out


def _shape_specs(plan: Plan) -> dict:
    """Fig. 11/12: shape relation sets over bins (σ = 0.5) and σ (12 bins)."""
    sets = {
        "1D": [("angle",), ("distance",), ("normal_distance",)],
        "angle-distance 2D": [("angle", "distance")],
        "angle-normal distance 2D": [("angle", "normal_distance")],
        "3D": [("angle", "distance", "normal_distance")],
    }
    out = {}
    for name, rels in sets.items():
        for b in plan.shape_bins:
            bins = b if len(rels[0]) < 3 else max(2, b // 2)
            out[(name, "bins", b)] = _spec(name, [HistogramSpec(r, bins, 0.5) for r in rels])
        for s in plan.sigmas:
            bins = 12 if len(rels[0]) < 3 else 6
            out[(name, "sigma", s)] = _spec(name, [HistogramSpec(r, bins, s) for r in rels])
    return out


def _sweep(cache, index, plan, specs: dict, calibrations, bases) -> list[SweepRow]:
    """One row per (calibration, spec); a spec met twice (a bin sweep's point
    on the σ sweep) is run once."""
    rows, done = [], {}
    for calibrate in calibrations:
        for (name, axis, value), spec in specs.items():
            settings = Settings(calibrate=calibrate, spec=spec)
            key = (calibrate, spec.histograms)
            if key not in done:
                done[key] = _protocol(cache, index, settings, plan, plan.sweep_seeds, bases)
            r = done[key]
            rows.append(SweepRow(name, axis, value, calibrate, r.mean, r.std))
    return rows


def _best(rows, specs, calibrate=True) -> tuple[FeatureSpec, SweepRow]:
    pool = [r for r in rows if r.calibrate == calibrate]
    top = max(pool, key=lambda r: r.mean)
    return specs[(top.set, top.axis, top.value)], top


def view_subsets(dataset: BopDataset) -> list[tuple[str, ...]]:
    """The views of the §IV-D ablation: the first 1, 2, ... RGBD sensors in
    name order, the last entry (all of them) written as ``()``."""
    names = dataset.rgbd_sensors()
    return [tuple(names[:n]) for n in range(1, len(names))] + [()]


def _curves(cache, index, plan: Plan, bases, subsets) -> dict:
    """Fig. 14: accuracy against training samples per object for 1, 2, ...
    views, over ``curve_splits`` splits × ``curve_seeds`` forest seeds."""
    splits = [
        learning_split(index, plan.curve, plan.test_per_object, s) for s in range(plan.curve_splits)
    ]
    ids = [(r[0], r[1]) for r in index]
    y = np.array([r[2] for r in index])
    out = {}
    for count, views in enumerate(subsets, 1):
        settings = Settings(views=views)
        X = cache.signatures(ids, settings, bases)
        out[str(count)] = {}
        for n in plan.curve:
            scores = [
                _fit_score(X, y, train[n], test, seed, settings)
                for test, train in splits
                for seed in range(plan.curve_seeds)
            ]
            acc = np.array([s["accuracy"] for s in scores])
            topk = [s["top_k_accuracy"] for s in scores]
            out[str(count)][str(n)] = CurvePoint(
                float(acc.mean()), float(acc.std()), acc.tolist(), topk
            )
    return out


def paired(a: CurvePoint, b: CurvePoint) -> Paired:
    """``a`` over ``b`` run by run (both over the same splits and seeds), in points."""
    diff = 100.0 * (np.array(a.runs) - np.array(b.runs))
    return Paired(float(diff.mean()), float(diff.std()), int((diff > 0).sum()), len(diff))


def _least(protocol: ProtocolResult, index, count: int = 3) -> list[LeastRecognised]:
    """§IV-F: the least recognised objects and what they are taken for."""
    labels, confusion = protocol.labels, np.array(protocol.confusion, float)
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
    dataset: BopDataset, cache_folder, plan: Plan, jobs: int = 1, log=None
) -> ExperimentResults:
    """Every experiment of §IV; returns the results (see the module docstring)."""
    with FeatureCache(cache_folder, dataset, jobs, log) as cache:
        return _run(dataset, cache, plan, log)


def _run(dataset: BopDataset, cache: FeatureCache, plan: Plan, log) -> ExperimentResults:
    t0 = time.perf_counter()
    index = _index(dataset, plan.objects)
    timings = {}

    def timed(name, fn):
        t = time.perf_counter()
        value = fn()
        timings[name] = time.perf_counter() - t
        if log:
            log(f"{name}: {timings[name]:.0f} s")
        return value

    cspecs, sspecs = _colour_specs(plan), _shape_specs(plan)
    bases = _bases([*cspecs.values(), *sspecs.values()])
    subsets = view_subsets(dataset)
    timed("features", lambda: _prefetch(cache, dataset, index, bases, subsets))

    def protocol(**kw):
        return _protocol(cache, index, Settings(**kw), plan, plan.seeds, bases)

    paper_configuration = timed(
        "paper_configuration",
        lambda: _protocol(
            cache, index, PAPER_SETTINGS, plan, plan.seeds, bases, depth=FOREST_PAPER_DEPTH
        ),
    )
    combined = timed("protocol", protocol)
    paper_signature = timed("paper_signature", lambda: protocol(spec=PRESETS["paper"]))
    paper = timed(
        "paper",
        lambda: _protocol(
            cache,
            index,
            Settings(spec=PRESETS["paper"]),
            plan,
            plan.seeds,
            bases,
            depth=FOREST_PAPER_DEPTH,
        ),
    )
    shape = timed("shape", lambda: protocol(spec=PRESETS["shape"]))
    colour = timed("colour", lambda: protocol(spec=PRESETS["colour"]))
    colour_raw = timed("colour_raw", lambda: protocol(calibrate=False, spec=PRESETS["colour"]))
    colour_paper = timed(
        "colour_paper", lambda: protocol(calibration="paper", spec=PRESETS["colour"])
    )
    colour_rows = timed(
        "colour_sweep", lambda: _sweep(cache, index, plan, cspecs, (True, False), bases)
    )
    shape_rows = timed("shape_sweep", lambda: _sweep(cache, index, plan, sspecs, (True,), bases))
    best_colour, best_colour_row = _best(colour_rows, cspecs)
    best_shape, best_shape_row = _best(shape_rows, sspecs)
    best = FeatureSpec("best", best_colour.histograms + best_shape.histograms)
    best_combined = timed("best", lambda: protocol(spec=best))
    curves = timed("curves", lambda: _curves(cache, index, plan, bases, subsets))
    every, largest = str(len(subsets)), str(max(plan.curve))
    views_over = {
        f"{every}-{k}": paired(curves[every][largest], curves[str(k)][largest])
        for k in range(1, len(subsets))
    }
    stereo = timed("stereo", lambda: protocol(sensor="stereo")) if has_stereo(dataset) else None
    named = [
        ("paper", "paper configuration", paper_configuration, PAPER["combined"]),
        ("combined", "combined (default)", combined, PAPER["combined"]),
        ("paper_signature", "combined, the paper's signature", paper_signature, PAPER["combined"]),
        ("combined_paper", "combined, the paper's signature and forest", paper, PAPER["combined"]),
        ("best_combined", "best combined of the sweeps", best_combined, PAPER["combined"]),
        ("shape", "shape only", shape, PAPER["shape"]),
        ("colour", "colour only", colour, PAPER["colour"]),
        (
            "colour_paper_calibration",
            "colour only, the paper's calibration",
            colour_paper,
            PAPER["colour"],
        ),
        ("colour_uncalibrated", "colour only, uncalibrated", colour_raw, PAPER["colour"]),
    ]
    if stereo is not None:
        stereo_figure = PAPER["combined"] - PAPER["kinect_vs_stereo"]
        named.append(("stereo", "stereo", stereo, stereo_figure))
    return ExperimentResults(
        rows=[protocol_row(key, name, r, figure) for key, name, r, figure in named],
        plan=plan,
        samples=len(index),
        objects=len({r[2] for r in index}),
        protocol=combined,
        calibration_by_held_out={
            "calibrated": colour.by_preset(),
            "paper_calibration": colour_paper.by_preset(),
            "uncalibrated": colour_raw.by_preset(),
        },
        colour_sweep=colour_rows,
        shape_sweep=shape_rows,
        best=Best(best_colour_row, best_shape_row, best.to_dict()),
        learning_curves=curves,
        views_over=views_over,
        least_recognised=_least(combined, index),
        top_k=float(np.mean(curves[every][largest].top_k)),
        features_computed=cache.computed,
        seconds={**timings, "total": time.perf_counter() - t0},
    )


def _bases(specs) -> dict:
    """Per relation tuple, the least common multiple of the bins asked for."""
    out: dict = {}
    for spec in (*specs, *PRESETS.values()):
        for h in spec.histograms:
            out[h.relations] = math.lcm(out.get(h.relations, 1), h.bins)
    return out


# what the paper ran (§III-H, §IV-B, C): its signature, eqs. (1, 2), all Kinect views
PAPER_SETTINGS = Settings(spec=PRESETS["paper"], calibration="paper")


def departures(result: ProtocolResult) -> list[str]:
    """Where a protocol result's configuration departs from the paper's."""
    s, paper = result.settings, PAPER_SETTINGS.to_dict()
    colour = any(set(h["relations"]) & set("LabHSV") for h in s["spec"]["histograms"])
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


def protocol_row(key: str, name: str, result: ProtocolResult, paper: float | None) -> Row:
    """One row of ``results.json``'s ``rows``: a configuration under the §IV-B protocol."""
    s = result.settings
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
        protocol="§IV-B: train on the other presets, test on the held-out one, each in turn",
        runs=len(result.runs),
        mean=result.mean,
        std=result.std,
        n_test=result.test_samples,
        n_no_object=result.test_no_object,
        n_train_no_object=result.train_no_object,
        paper=paper,
    )


def has_stereo(dataset: BopDataset) -> bool:
    """Whether the dataset's first scene has stereo pairs (§IV-E needs them)."""
    kinds = dataset.view_kinds(dataset.scene_ids()[0]).values()
    return "stereo-left" in kinds


def _prefetch(cache: FeatureCache, dataset: BopDataset, index, bases: dict, subsets) -> None:
    """Every histogram the experiments need at its base bins, one pass per
    (sensor, views, calibration) over the samples."""
    ids = [(r[0], r[1]) for r in index]
    groups = list(bases.items())
    default = [(h.relations, bases[h.relations]) for h in DEFAULT.histograms]
    colour = [(h.relations, bases[h.relations]) for h in PRESETS["colour"].histograms]
    cache.counts(ids, "kinect", (), CALIBRATION, groups)
    cache.counts(ids, "kinect", (), None, groups)
    cache.counts(ids, "kinect", (), "paper", colour)
    for views in subsets[:-1]:
        cache.counts(ids, "kinect", views, CALIBRATION, default)
    if has_stereo(dataset):
        cache.counts(ids, "stereo", (), CALIBRATION, default)
