"""What a recognised cluster is aligned to (paper §V step 3).

The model to align is the nearest training sample of the recognised object
(L1 distance between signatures, :meth:`References.nearest`; the
``POSE_REFERENCES`` nearest are tried), its cloud in the object's frame; or,
with ``source="mesh"``, points sampled on the object's mesh.
"""

from __future__ import annotations

import numpy as np

from texrel.bop import MeshModel
from texrel.clouds import References, fuse_clouds
from texrel.defaults import POSE_MESH_POINTS, POSE_REFERENCES
from texrel.errors import TexrelError
from texrel.texlets import Texlets

__all__ = ["SOURCES", "alignment_targets", "mesh_cloud"]

SOURCES = ("training", "mesh")


def mesh_cloud(model: MeshModel, count: int = POSE_MESH_POINTS, seed: int = 0) -> Texlets:
    """Points sampled evenly over a mesh's surface, thinned like a sensed cloud.

    Parameters
    ----------
    model : MeshModel
        A model from :func:`texrel.bop.read_model_ply` (mm).
    count : int
        Number of surface samples (area-weighted, trimesh's
        ``sample_surface``) before thinning.
    seed : int

    Returns
    -------
    Texlets in the object's frame: pts in metres, the faces' normals and the
    vertex colours interpolated at each sample (mid-grey for a model without
    colours).
    """
    import trimesh

    mesh = model.trimesh()
    if not mesh.area > 0:
        raise TexrelError("mesh has no surface to sample")
    pts, face, bary = trimesh.sample.sample_surface(mesh, count, seed=seed, return_barycentric=True)
    if model.colors is None:
        colour = np.full((count, 3), 0.5)
    else:
        corners = model.colors[model.faces[face]].astype(np.float64)
        colour = np.einsum("nk,nkd->nd", bary, corners) / 255.0
    normals = np.asarray(mesh.face_normals)[face]
    return fuse_clouds([Texlets(np.asarray(pts) / 1000.0, normals, colour)])


def alignment_targets(
    refs: References, obj_id: int, x: np.ndarray, source: str, meshes: dict | None = None
) -> list[tuple[int | None, Texlets, np.ndarray]]:
    """The models to align to a cluster recognised as ``obj_id``.

    Parameters
    ----------
    refs : References
        The recogniser's pose references.
    obj_id : int
    x : (spec.size,) float64
        The cluster's signature.
    source : {"training", "mesh"}
    meshes : dict obj_id -> Texlets, optional
        Object-frame models for ``source="mesh"`` (e.g. :func:`mesh_cloud`).

    Returns
    -------
    list of (reference, cloud, rests): the ``POSE_REFERENCES`` training
    samples nearest to ``x``, nearest first, each with its row, its cloud in
    the object's frame and the orientation (1, 3, 3) it rested in; or, for a
    mesh, (None, the mesh's cloud, every orientation (r, 3, 3) the object
    rested in during training); empty when there is no mesh for the object.

    Raises
    ------
    TexrelError
        When ``refs`` hold no training sample of ``obj_id``.
    """
    if not (refs.obj_ids == obj_id).any():
        raise TexrelError(f"the model holds no training sample of object {obj_id}")
    if source == "training":
        nearest = refs.nearest(obj_id, x, POSE_REFERENCES)
        return [(int(k), refs.cloud(k), refs.poses[k][None, :3, :3]) for k in nearest]
    if meshes is not None and obj_id in meshes:
        rests = refs.poses[refs.obj_ids == obj_id][:, :3, :3]
        return [(None, meshes[obj_id], rests)]
    return []
