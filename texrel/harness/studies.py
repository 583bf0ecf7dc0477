"""The paper's §IV-C studies, its relation sets, and the rows of ``results.json``.

- §IV-C: the studies of Figs. 9–12 with the paper's forest and calibration
  (see :func:`_studies`) over the relation sets by the paper's names
  (:data:`LAB`, :data:`HSV`, :data:`SHAPE` and the arrangements of Fig. 11
  and its shape counterpart); like the paper, they choose their bins, σ
  and arrangements on the runs they report, and the row built from their
  choice says so.
- The rows: a configuration under the §IV-B protocol
  (:mod:`texrel.harness.protocol`) each (:func:`protocol_row`). The first
  row is the paper's configuration; every other row names where it departs
  from it (:func:`departures`), and carries the ceiling of the cues its
  signature sees (:mod:`texrel.harness.cues`).
- The base bins every histogram is counted at, so that the studies' bins
  are re-binnings of one count (:func:`_bases`).
"""

from __future__ import annotations

import math
from dataclasses import replace
from itertools import combinations

import numpy as np

from texrel.defaults import FOREST_MIN_SPLIT, FOREST_PAPER_DEPTH
from texrel.features import PRESETS, FeatureSpec, HistogramSpec
from texrel.harness.cues import ceiling, cue_groups, cues, told_apart
from texrel.harness.protocol import PAPER_SETTINGS, PROTOCOL, _protocol
from texrel.harness.results import Best, Plan, ProtocolResult, Row, SweepRow

__all__ = [
    "COLOUR_ARRANGEMENTS",
    "HSV",
    "LAB",
    "SHAPE",
    "SHAPE_ARRANGEMENTS",
    "SWEEP_CONFIG",
    "departures",
    "protocol_row",
]


def _subsets(relations: dict[str, str]) -> dict[str, tuple[str, ...]]:
    """Every non-empty subset of three relations (the paper's name -> the
    relation), named by the paper's names joined with ``-``: each alone,
    then the pairs, then all three, as the paper's figures order them."""
    names = list(relations)
    return {
        "-".join(c): tuple(relations[n] for n in c)
        for k in range(1, len(names) + 1)
        for c in combinations(names, k)
    }


# the relation sets of §IV-C by the paper's names (Figs. 9, 10, 12)
LAB = _subsets({"a": "a", "b": "b", "L": "L"})
HSV = _subsets({"Hue": "H", "Saturation": "S", "Value": "V"})
SHAPE = _subsets({"Angle": "angle", "Distance": "distance", "NormalDistance": "normal_distance"})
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
