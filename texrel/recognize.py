"""From a capture to an object identity (paper §III-H, §IV-F, §V step 1).

The front end (:mod:`texrel.front_end`) gives the signature of an object's
fused texlets; the forest's trees (:mod:`texrel.voting`) vote on it. A
capture with nothing on the table gives an explicit "no object" result; a
confidence below 0.25 means "unknown" (§V). A model is saved and loaded as
a file of plain arrays (:mod:`texrel.model_file`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from texrel.capture import Capture
from texrel.classifier import TexletForest
from texrel.clouds import References
from texrel.defaults import CANDIDATE_THRESHOLD
from texrel.front_end import Settings, describe
from texrel.model_file import read_model, write_model
from texrel.voting import node_tables, pack_trees, tree_votes

__all__ = ["Model", "Recognition", "load_model"]


@dataclass(frozen=True)
class Recognition:
    """``obj_id`` (None: no object, or unknown below the threshold), the vote
    ``confidence`` and the ``candidates`` (obj_id, confidence) of §IV-F."""

    obj_id: int | None
    confidence: float
    candidates: tuple[tuple[int, float], ...]


class Model:
    """A trained recogniser: settings plus the forest's trees as node arrays."""

    def __init__(
        self,
        settings: Settings,
        classes: np.ndarray,
        trees: list[dict],
        references: References | None = None,
    ):
        self.settings, self.classes, self.trees = settings, np.asarray(classes), trees
        self.references = references

    @staticmethod
    def from_forest(
        settings: Settings, forest: TexletForest, references: References | None = None
    ) -> Model:
        return Model(settings, forest.classes_, node_tables(forest), references)

    @cached_property
    def _packed(self) -> tuple[np.ndarray, ...]:
        """The trees packed for voting (:func:`texrel.voting.pack_trees`)."""
        return pack_trees(self.trees)

    def votes(self, X: np.ndarray) -> np.ndarray:
        """(n, C) tree votes, the same as the forest's."""
        X = np.ascontiguousarray(np.atleast_2d(np.asarray(X, np.float64)))
        return tree_votes(X, *self._packed, len(self.classes))

    def classify(self, x: np.ndarray | None, threshold: float = CANDIDATE_THRESHOLD) -> Recognition:
        """Identify a signature; None (no object) gives the "no object" result."""
        if x is None:
            return Recognition(None, 0.0, ())
        share = self.votes(x)[0] / len(self.trees)
        order = np.argsort(-share, kind="stable")
        cands = tuple(
            (int(self.classes[k]), float(share[k])) for k in order if share[k] >= threshold
        )
        best = order[0]
        obj = int(self.classes[best]) if share[best] >= threshold else None
        return Recognition(obj, float(share[best]), cands)

    def recognise(
        self, capture: Capture, cluster: int = 0, threshold: float = CANDIDATE_THRESHOLD
    ) -> Recognition:
        """Identify one object of a capture."""
        return self.classify(describe(capture, self.settings, cluster), threshold)

    def save(self, path) -> None:
        """Write the model as an ``.npz`` of plain arrays (:mod:`texrel.model_file`)."""
        write_model(path, self.settings, self.classes, self.trees, self.references)


def load_model(path) -> Model:
    """Read a model written by :meth:`Model.save` (no code is executed)."""
    return Model(*read_model(path))
