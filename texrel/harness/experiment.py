"""The paper's experiments (§IV) on a generated dataset, run together.

:func:`run` runs every experiment of §IV over one feature cache, whose
histograms it computes first in one pass per sensor, views and
calibration (:func:`_prefetch`); :func:`run_rows` only some rows of the
§IV-B protocol.

- §IV-B: the protocol and its configurations, :mod:`texrel.harness.protocol`.
- §IV-C: the studies of Figs. 9–12 and the rows, :mod:`texrel.harness.studies`.
- §IV-D: learning curves, :mod:`texrel.harness.curves`.
- §IV-E: Kinect vs stereo in the paper's configuration, a row of the
  protocol when the dataset has stereo pairs, else a row not measured.
- §IV-F: the least recognised objects, their confusions
  (:mod:`texrel.harness.curves`).

The project's defaults are chosen by
:func:`texrel.harness.validation.validate` on another dataset; :func:`run`
carries that validation into its results after checking that it saw none
of the reported samples.

Every figure's numbers go to ``results.json``; :mod:`texrel.harness.figures`
draws the plots and :mod:`texrel.harness.report` writes ``report.md``.
``quick`` runs the same code on a small subset (fewer objects, samples,
sweep points and seeds).
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from texrel.dataset import BopDataset
from texrel.defaults import CALIBRATION, FOREST_PAPER_DEPTH
from texrel.errors import TexrelError
from texrel.features import DEFAULT, PRESETS, FeatureSpec
from texrel.harness.cues import cue_keys, seen_colours
from texrel.harness.curves import _curves, _least, paired, view_subsets
from texrel.harness.features_cache import FeatureCache
from texrel.harness.protocol import (
    CONFIGURATIONS,
    PAPER_SETTINGS,
    _configuration,
    _index,
    _protocol,
    has_stereo,
    not_measured,
)
from texrel.harness.results import PAPER, ExperimentResults, Plan, Row, Validation
from texrel.harness.studies import SWEEP_CONFIG, _bases, _studies, protocol_row
from texrel.harness.validation import check_disjoint
from texrel.relations import COLOUR_RELATIONS

__all__ = ["run", "run_rows"]


def run(
    dataset: BopDataset,
    cache_folder,
    plan: Plan,
    jobs: int = 1,
    log=None,
    validation: Validation | None = None,
) -> ExperimentResults:
    """Every experiment of §IV; returns the results (see the module docstring).

    ``validation`` (:func:`texrel.harness.validation.validate` on another
    dataset) is carried into the results, after a check that it did not see
    this dataset's samples.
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

    missing = not_measured(dataset)
    keys_run = [k for k in CONFIGURATIONS if k not in {m.key for m in missing}]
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
        not_measured=missing,
    )


def run_rows(
    dataset: BopDataset, cache_folder, plan: Plan, keys, jobs: int = 1, log=None
) -> list[Row]:
    """Only the configurations ``keys`` (of
    :data:`texrel.harness.protocol.CONFIGURATIONS`) under the §IV-B protocol,
    as :func:`run` reports them: for re-running, say, the colour rows after a
    change to colour, without the studies and curves.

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
        One per key the dataset can measure, in order; those it cannot
        (stereo without stereo images) are left out, and
        :func:`texrel.harness.protocol.not_measured` says why.

    Raises
    ------
    TexrelError
        For an empty or unknown key.
    """
    keys = list(dict.fromkeys(keys))
    unknown = [k for k in keys if k not in CONFIGURATIONS]
    if not keys or unknown:
        raise TexrelError(f"rows must be some of {list(CONFIGURATIONS)}, got {keys}")
    missing = {m.key for m in not_measured(dataset, keys)}
    keys = [k for k in keys if k not in missing]
    if not keys:
        return []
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
