"""The forest's vote, compiled (paper §III-H, eq. 9).

A trained :class:`~texrel.classifier.TexletForest` is kept as its trees'
node tables (plain arrays: what a model file stores); packed end to end,
they are walked by one numba loop that counts each class's tree votes, the
same votes as the forest's, without scikit-learn at prediction time.
"""

from __future__ import annotations

import numpy as np
from numba import njit

import texrel.jit  # noqa: F401  (numba's threading layer)
from texrel.classifier import TexletForest

__all__ = ["node_tables", "pack_trees", "tree_votes"]


def node_tables(forest: TexletForest) -> list[dict]:
    """Each tree of a fitted forest as its node arrays: ``left`` and
    ``right`` children (-1 at a leaf), the split ``feature`` and
    ``threshold``, and the class each node's leaf votes for (``leaf``)."""
    trees = []
    for est in forest.estimators_:
        t = est.tree_
        leaf = est.classes_[np.argmax(t.value[:, 0, :], axis=1)].astype(np.int64)
        trees.append(
            {
                "left": t.children_left.astype(np.int64),
                "right": t.children_right.astype(np.int64),
                "feature": t.feature.astype(np.int64),
                "threshold": t.threshold.astype(np.float64),
                "leaf": leaf,
            }
        )
    return trees


def pack_trees(trees: list[dict]) -> tuple[np.ndarray, ...]:
    """The trees' node tables end to end (children as indices into them)
    and each tree's root: the arguments of :func:`tree_votes` before the
    class count."""
    sizes = [len(t["left"]) for t in trees]
    roots = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    children = [
        np.concatenate(
            [np.where(t[key] >= 0, t[key] + r, -1) for t, r in zip(trees, roots, strict=True)]
        )
        for key in ("left", "right")
    ]
    rest = [np.concatenate([t[key] for t in trees]) for key in ("feature", "threshold")]
    leaf = np.concatenate([t["leaf"] for t in trees])
    return (*children, *rest, leaf, roots)


@njit(cache=True)  # no fastmath: a NaN feature goes right, as in scikit-learn
def tree_votes(X, left, right, feature, threshold, leaf, roots, classes):
    """(n, classes) votes of the trees packed by :func:`pack_trees`."""
    out = np.zeros((len(X), classes), np.int64)
    for s in range(len(X)):
        for root in roots:
            node = root
            while left[node] >= 0:
                node = left[node] if X[s, feature[node]] <= threshold[node] else right[node]
            out[s, leaf[node]] += 1
    return out
