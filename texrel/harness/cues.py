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

Equal vertex colours are the colours under D65 for the CIE observer; the
cameras may see two such objects apart (metamers: different spectra) under
some lights and alike under others. :func:`seen_colours` reads what the
cameras saw of the objects that share a model colour, per lighting preset,
and :func:`ceiling` then counts, under each held-out preset, the objects the
cameras saw within :data:`~texrel.defaults.SEEN_ALIKE_DE00` of each other as
one colour.

A row above its ceiling tells apart objects that share every cue it sees:
:func:`told_apart` names them, the groups whose members' recalls sum above
one (about one when they look alike to the signature).
"""

from __future__ import annotations

import numpy as np

from texrel.bop import MeshModel
from texrel.colour import srgb_to_lab
from texrel.defaults import SEEN_ALIKE_DE00, SEEN_SAMPLES
from texrel.relations import COLOUR_RELATIONS

__all__ = [
    "COLOUR_SHARE_STEP",
    "ceiling",
    "cue_groups",
    "cue_keys",
    "cues",
    "seen_colours",
    "told_apart",
]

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


def seen_colours(dataset, index, keys: dict[str, dict[int, object]]) -> dict:
    """What the first RGBD camera saw of each object that shares its model
    colour with another, per lighting preset.

    Parameters
    ----------
    dataset : BopDataset
    index : sequence of (scene_id, im_id, obj_id, preset)
        Single-object samples.
    keys : dict
        :func:`cue_keys` of the objects.

    Returns
    -------
    dict (obj_id, preset) -> (3,) float64
        The median over up to :data:`~texrel.defaults.SEEN_SAMPLES` samples
        of the CIELAB of the mean sRGB of the object's visible pixels.
    """
    colour = keys["colour"]
    shared = {k for k in colour if sum(v == colour[k] for v in colour.values()) > 1}
    labs: dict[tuple[int, str], list] = {}
    for scene_id, im_id, obj_id, preset in index:
        got = labs.setdefault((obj_id, preset), [])
        if obj_id not in shared or len(got) >= SEEN_SAMPLES:
            continue
        sample = dataset.read(scene_id, im_id, kinds=("rgbd",))
        view = sample.capture.rgbd_views[0]
        mask = sample.truth.masks[view.name] == 1
        if mask.any():
            got.append(srgb_to_lab(view.rgb[mask].mean(axis=0) / 255.0))
    return {key: np.median(v, axis=0) for key, v in labs.items() if v}


def _de00(a, b) -> float:
    import colour

    return float(colour.delta_E(a, b, method="CIE 2000"))


def _seen_key(keys, colours: dict, preset: str, obj_ids) -> dict[int, object]:
    """Colour keys under ``preset``: the model's key and, among the objects
    that share it, the group of those the camera saw alike (single link)."""
    out = {}
    by_key: dict[object, list[int]] = {}
    for k in obj_ids:
        by_key.setdefault(keys["colour"][k], []).append(k)
    for key, members in by_key.items():
        group = {k: k for k in members}
        for i, a in enumerate(members):
            for b in members[i + 1 :]:
                la, lb = colours.get((a, preset)), colours.get((b, preset))
                if la is None or lb is None or _de00(la, lb) < SEEN_ALIKE_DE00:
                    ga, gb = group[a], group[b]
                    group = {k: (ga if g == gb else g) for k, g in group.items()}
        out.update({k: (key, group[k]) for k in members})
    return out


def ceiling(keys: dict[str, dict[int, object]], seen, obj_ids, colours=None) -> float:
    """The best mean per-object recall over ``obj_ids`` of a signature that
    sees only the cues ``seen`` (see the module docstring).

    Parameters
    ----------
    keys : dict
        :func:`cue_keys` of (at least) the objects ``obj_ids``.
    seen : sequence of str
        Cues the signature sees (:func:`cues`).
    obj_ids : sequence of int
    colours : dict or None
        :func:`seen_colours`: the ceiling is then the mean over the presets
        they cover (each held out once by the protocol) of the ceiling with
        the colours the camera saw under it; None: the model colours.
    """
    obj_ids = sorted(set(obj_ids))
    presets = sorted({p for _, p in colours}) if colours and "colour" in seen else [None]
    out = []
    for preset in presets:
        per = dict(keys)
        if preset is not None:
            per["colour"] = _seen_key(keys, colours, preset, obj_ids)
        groups = {tuple(per[cue][k] for cue in seen) for k in obj_ids}
        out.append(len(groups) / len(obj_ids))
    return float(np.mean(out))


def cue_groups(keys: dict[str, dict[int, object]], seen, obj_ids) -> list[tuple[int, ...]]:
    """The objects of ``obj_ids`` that share every cue in ``seen`` by their
    models (model colours), as sorted groups of two or more."""
    by: dict[tuple, list[int]] = {}
    for k in sorted(set(obj_ids)):
        by.setdefault(tuple(keys[cue][k] for cue in seen), []).append(k)
    return [tuple(g) for g in by.values() if len(g) > 1]


def told_apart(labels, confusion, groups) -> list[dict]:
    """The groups whose members' recalls sum above one, most first.

    Parameters
    ----------
    labels : sequence of int
        The confusion's labels (rows: true labels).
    confusion : (L, L) counts
    groups : sequence of tuple of int
        :func:`cue_groups`.

    Returns
    -------
    list of dict: ``objects`` (the group), ``recall_sum`` (rounded to 0.01).
    Objects that share every cue a signature sees draw their signatures
    from one distribution, so their recalls sum to about one; a sum near
    the group's size says the signature sees a cue the ceiling does not
    count.
    """
    c = np.asarray(confusion, dtype=np.float64)
    at = {label: i for i, label in enumerate(labels)}
    out = []
    for group in groups:
        rows = [at[k] for k in group if k in at and c[at[k]].sum() > 0]
        total = round(float(sum(c[i, i] / c[i].sum() for i in rows)), 2)
        if total > 1.0:
            out.append({"objects": list(group), "recall_sum": total})
    return sorted(out, key=lambda d: -d["recall_sum"])
