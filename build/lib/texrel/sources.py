"""Captures with their ground truth from any source: organised PCDs (a file
or a folder of them) or a BOP dataset (every split folder it has).

What the sensor statistics and the segmentation report read; each capture
comes with its per-view instance maps where the source has them, and
whether those maps come from the depth (a PCD's labels cover only points
with depth; a BOP dataset's visible masks cover every visible pixel).
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from texrel.capture import Capture
from texrel.errors import TexrelError

__all__ = ["Source", "read_captures"]


@dataclass(frozen=True, eq=False)
class Source:
    """One capture of a source.

    Attributes
    ----------
    name : str
        The PCD file's stem, or ``<split>/<scene_id>/<im_id>`` of a BOP image.
    capture : Capture
    masks : dict view name -> (H, W) int32, or None
        Instance maps (0 none, k instance k); None where the source has no
        ground truth (a PCD without labels).
    from_depth : bool
        The masks cover only pixels with depth.
    path : Path
        The file or dataset read.
    obj_ids : tuple of int, or None
        The object id of instance k + 1 (a BOP dataset's); None where the
        source names no objects (a PCD's parts).
    """

    name: str
    capture: Capture
    masks: dict[str, np.ndarray] | None
    from_depth: bool
    path: Path
    obj_ids: tuple[int, ...] | None = None


def _natural(path: Path):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", path.name)]


def read_captures(path, limit: int | None = None, skip=None) -> Iterator[Source]:
    """The captures of a source, in order (PCD files by name, numbers as numbers).

    Parameters
    ----------
    path : str or Path
        An organised PCD, a folder of them, or a BOP dataset.
    limit : int or None
        Read at most this many captures.
    skip : callable (Path, TexrelError) or None
        Called for each PCD of a folder that cannot be read as a capture
        (one not organised, say), which is then left out; None: such a file
        raises. A file given alone always raises.
    """
    from texrel.dataset import BopDataset
    from texrel.pcd import read_pcd

    path = Path(path)
    if limit is not None and limit < 1:
        raise TexrelError(f"limit must be >= 1, got {limit}")
    if path.is_file():
        files = [path]
    elif path.is_dir() and any(path.glob("*.pcd")):
        files = sorted(path.glob("*.pcd"), key=_natural)
    else:
        files = []
    if files:
        for f in files[:limit]:
            try:
                scan = read_pcd(f)
            except TexrelError as err:
                if skip is None or path.is_file():
                    raise
                skip(f, err)
                continue
            masks = {scan.view.name: scan.parts} if scan.labels else None
            yield Source(f.stem, scan.capture, masks, True, f)
        return
    if not path.is_dir():
        raise TexrelError(f"{path}: no such PCD file or folder")
    splits = [s for s in ("train", "test", "val") if (path / s).is_dir()]
    if not splits:
        raise TexrelError(f"{path}: neither PCD files nor a BOP dataset (no train/ or test/)")
    n = 0
    for split in splits:
        data = BopDataset(path, split)
        for scene_id in data.scene_ids():
            for im_id in data.image_ids(scene_id):
                if limit is not None and n >= limit:
                    return
                sample = data.read(scene_id, im_id, kinds=("rgbd",))
                n += 1
                masks = {v.name: sample.truth.masks.get(v.name) for v in sample.capture.rgbd_views}
                name = f"{split}/{scene_id:06d}/{im_id:06d}"
                ids = tuple(o.obj_id for o in sample.truth.objects)
                yield Source(name, sample.capture, masks, False, path, ids)
