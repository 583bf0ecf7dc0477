"""The paper's learning curves (§IV-D) and least recognised objects (§IV-F).

- §IV-D: learning curves in the paper's configuration, 1…20 training
  samples per object drawn across all presets (10 test), with the first
  1, 2, ... of the dataset's RGBD sensors (each subset segmented, fused and
  described alone), over splits × forest seeds; top-k at 0.25 there.
- §IV-F: the least recognised objects, their confusions.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from texrel.dataset import BopDataset
from texrel.defaults import FOREST_PAPER_DEPTH
from texrel.harness.protocol import PAPER_SETTINGS, _fit_score, _pooled, learning_split
from texrel.harness.results import CurvePoint, LeastRecognised, Paired, Plan

__all__ = ["paired", "view_subsets"]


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
    a pooled confusion (:func:`texrel.harness.protocol._pooled`)."""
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
