"""The recogniser's Random Forest (paper §III-H) as a scikit-learn estimator.

M = 100 randomised classification trees, each trained on a random half of
the training set drawn without replacement (γ = 0.5), Gini impurity, nodes
with fewer than 5 samples not split, and ⌊log2|f| + 1⌋ features tried per
split. Trees grow to depth 20, not the paper's 10: with 100 objects, 10
levels leave many leaves mixed (the experiments measure both). The
prediction is the class with most tree votes; its confidence is the share of
trees that voted for it (eq. 9), not scikit-learn's mean of leaf class
fractions. The candidates of §IV-F are the classes whose vote share reaches
a threshold (0.25: at most 4).
"""

from __future__ import annotations

import contextlib
import math
import warnings

import numpy as np
import sklearn
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.tree import DecisionTreeClassifier
from sklearn.utils import check_random_state
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, validate_data

from texrel.defaults import (
    FOREST_MAX_DEPTH,
    FOREST_MIN_SPLIT,
    FOREST_SUBSAMPLE,
    FOREST_TREES,
)

__all__ = ["TexletForest"]


@contextlib.contextmanager
def _one_row_per_class_allowed():
    """Silence scikit-learn's "unique classes > 50 %" warning: one sample per
    object is still classification."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "The number of unique classes", UserWarning)
        yield


class TexletForest(ClassifierMixin, BaseEstimator):
    """Random Forest with the paper's sampling, split rule and vote confidence.

    Parameters
    ----------
    n_estimators : int
        Trees (M).
    subsample : float
        Share of the training set each tree sees, drawn without replacement (γ).
    max_depth : int
        Deepest split level of a tree.
    min_samples_split : int
        Nodes with fewer samples become leaves.
    random_state : int, Generator-compatible seed, or None
    n_jobs : int
        Threads growing trees (the forest does not depend on it).

    Attributes
    ----------
    classes_ : (C,) array of the labels seen in ``fit``.
    estimators_ : list of DecisionTreeClassifier, trained on class indices.
    max_features_ : int, features tried per split.
    """

    def __init__(
        self,
        n_estimators: int = FOREST_TREES,
        subsample: float = FOREST_SUBSAMPLE,
        max_depth: int = FOREST_MAX_DEPTH,
        min_samples_split: int = FOREST_MIN_SPLIT,
        random_state=None,
        n_jobs: int = 1,
    ):
        self.n_estimators = n_estimators
        self.subsample = subsample
        self.max_depth = max_depth
        self.min_samples_split = min_samples_split
        self.random_state = random_state
        self.n_jobs = n_jobs

    def fit(self, X, y):
        """Train the trees; returns self."""
        X, y = validate_data(self, X, y)
        X32 = np.asarray(X, dtype=np.float32)  # the trees' dtype, converted once for all
        with _one_row_per_class_allowed():
            check_classification_targets(y)
        self.classes_, index = np.unique(y, return_inverse=True)
        if not 0 < self.subsample <= 1:
            raise ValueError(f"subsample must be in (0, 1], got {self.subsample}")
        rng = check_random_state(self.random_state)
        n, f = X.shape
        size = max(1, round(self.subsample * n))
        self.max_features_ = min(f, math.floor(math.log2(f) + 1))
        draws = [
            (rng.choice(n, size=size, replace=False), rng.randint(np.iinfo(np.int32).max))
            for _ in range(self.n_estimators)
        ]

        def grow(draw):
            rows, seed = draw
            tree = DecisionTreeClassifier(
                criterion="gini",
                max_depth=self.max_depth,
                min_samples_split=self.min_samples_split,
                max_features=self.max_features_,
                random_state=seed,
            )
            with sklearn.config_context(skip_parameter_validation=True):  # set per thread
                return tree.fit(X32[rows], index[rows], check_input=False)

        with _one_row_per_class_allowed():  # a half-sample may too
            if self.n_jobs > 1:  # tree fitting releases the GIL; the draws fix the result
                from concurrent.futures import ThreadPoolExecutor

                with ThreadPoolExecutor(self.n_jobs) as pool:
                    self.estimators_ = list(pool.map(grow, draws))
            else:
                self.estimators_ = [grow(d) for d in draws]
        return self

    def votes(self, X) -> np.ndarray:
        """(n, C) int: how many trees vote for each class."""
        check_is_fitted(self)
        X = validate_data(self, X, reset=False)
        out = np.zeros((len(X), len(self.classes_)), np.int64)
        rows = np.arange(len(X))
        for tree in self.estimators_:  # a tree predicts class indices (its labels)
            out[rows, tree.predict(X).astype(np.int64)] += 1
        return out

    def predict_proba(self, X) -> np.ndarray:
        """(n, C) float: vote shares, columns in ``classes_`` order."""
        return self.votes(X) / len(self.estimators_)

    def predict(self, X) -> np.ndarray:
        """(n,) the class with most votes (ties to the first in ``classes_``)."""
        votes = self.votes(X)
        return self.classes_[np.argmax(votes, axis=1)]
