"""What each cue can tell apart: objects that share a shape or a colour, and
the accuracy a signature that sees only some cues can reach at best.

Two objects share a shape when their models have the same extents, surface
area and volume (to 0.01 mm, mm², mm³; a model's tessellation does not
change them), and share a colour when their models carry the same vertex
colours over the same shares of their surface (to 2 %). Colour relations
are the mean colours of texlet pairs over all pairs, so two prints of the
same inks on the same shares (stripes and a checker of half black, half
white) give the same histograms up to the texlets that straddle an edge.
A signature of shape relations alone cannot tell apart
objects of one shape; one of colour relations alone cannot tell apart
objects of one colour (up to what shading adds). If a group of objects
draws its signatures from one distribution, their recalls sum to 1 in
expectation (a finite test set can put the sum a little above or below),
so the mean per-object recall (the protocol's accuracy) is at most the
number of groups over the number of objects: the cue's *ceiling*.
"""

from __future__ import annotations

import numpy as np

from texrel.bop import MeshModel
from texrel.relations import COLOUR_RELATIONS

__all__ = ["COLOUR_SHARE_STEP", "ceiling", "cue_keys", "cues"]

COLOUR_SHARE_STEP = 0.02  # surface shares of a model's colours are compared in these steps


def _face_areas(model: MeshModel) -> np.ndarray:
    tri = model.pts[model.faces]
    return 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)


def _shape_key(model: MeshModel) -> tuple:
    tri = model.pts[model.faces]
    volume = abs(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum()) / 6.0
    extents = np.ptp(model.pts, axis=0)
    return tuple(np.round([*extents, _face_areas(model).sum(), volume], 2).tolist())


def _colour_key(model: MeshModel) -> tuple | None:
    if model.colors is None:
        return None
    weight = np.zeros(len(model.pts))
    np.add.at(weight, model.faces.ravel(), np.repeat(_face_areas(model) / 3.0, 3))
    colours, which = np.unique(model.colors, axis=0, return_inverse=True)
    share = np.bincount(which.ravel(), weights=weight, minlength=len(colours)) / weight.sum()
    steps = np.round(share / COLOUR_SHARE_STEP).astype(int)
    return tuple((tuple(c), int(s)) for c, s in zip(colours.tolist(), steps, strict=True) if s > 0)


def cue_keys(models: dict[int, MeshModel]) -> dict[str, dict[int, object]]:
    """Per cue (``shape``, ``colour``), each object's key: objects with equal
    keys share the cue.

    Parameters
    ----------
    models : dict obj_id -> MeshModel
    """
    return {
        "shape": {k: _shape_key(m) for k, m in models.items()},
        "colour": {k: _colour_key(m) for k, m in models.items()},
    }


def cues(relations) -> tuple[str, ...]:
    """The cues a signature's relation tuples see: ``shape``, ``colour`` or both."""
    names = {r for rel in relations for r in rel}
    return tuple(
        cue
        for cue, seen in (("shape", names - COLOUR_RELATIONS), ("colour", names & COLOUR_RELATIONS))
        if seen
    )


def ceiling(keys: dict[str, dict[int, object]], seen, obj_ids) -> float:
    """The best mean per-object recall over ``obj_ids`` of a signature that
    sees only the cues ``seen`` (see the module docstring).

    Parameters
    ----------
    keys : dict
        :func:`cue_keys` of (at least) the objects ``obj_ids``.
    seen : sequence of str
        Cues the signature sees (:func:`cues`).
    obj_ids : sequence of int
    """
    obj_ids = sorted(set(obj_ids))
    groups = {tuple(keys[cue][k] for cue in seen) for k in obj_ids}
    return len(groups) / len(obj_ids)
