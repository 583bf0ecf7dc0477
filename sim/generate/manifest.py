"""A dataset's manifest: what it is made of, what texrel reads of it, and shards joined.

The manifest (``manifest.json``) holds a dataset's arguments, input hashes,
versions and counts; :func:`prepare` makes a folder ready for it and refuses
a re-run with other arguments. :func:`merge_shards` joins the folders of a
run split into shards (:func:`sim.generate.plan.shard_of`) into the files of
one run.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
from dataclasses import asdict
from pathlib import Path

import numpy as np

from sim.generate.plan import GenerateConfig, Task
from sim.output import SAMPLES, assemble_scene
from texrel.bop import read_json, write_json
from texrel.dataset_info import DATASET_INFO, DatasetInfo, write_dataset_info
from texrel.errors import TexrelError

__all__ = ["dataset_info", "input_hashes", "manifest", "merge_shards", "prepare", "sha256"]

MANIFEST = "manifest.json"
# how a sample's seeds drive placement, rendering and sensing: a dataset made by
# another generator version is not continued (2: one generator per sample, placement
# first, then the sensors' seed; scipy's uniform rotations; 3: sensor effects;
# 4: spectral colour; 5: amodal masks; 6: the cell's fixtures in view; 7: the table's
# finish, pile tables, randomised conditions)
GENERATOR_VERSION = 7


def sha256(path) -> str:
    """The SHA-256 of the file at ``path``, as hex digits."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def input_hashes(config: GenerateConfig) -> dict[str, str]:
    """The SHA-256 of the cell and object-set files a dataset is made from."""
    return {"scene": sha256(config.scene), "objects": sha256(config.objects)}


def _versions() -> dict:
    import cv2
    import open3d
    import pybullet  # noqa: F401  (its version is not exposed; the wheel pins it)

    import texrel

    return {
        "texrel": texrel.__version__,
        "numpy": np.__version__,
        "open3d": open3d.__version__,
        "opencv": cv2.__version__,
        "python": sys.version.split()[0],
    }


def manifest(config: GenerateConfig, tasks: list[Task]) -> dict:
    """What a dataset is made of: its arguments, input hashes, versions and
    counts. ``config.sensors`` is recorded when some of the cell's sensors
    were chosen; a dataset of every sensor has no ``sensors`` key, so its
    manifest is the one it had before the choice existed."""
    args = asdict(config)
    if args["sensors"] is None:
        del args["sensors"]
    return {
        "generator": GENERATOR_VERSION,
        "config": args,
        "hashes": input_hashes(config),
        "versions": _versions(),
        "counts": {"scenes": len({t.scene_id for t in tasks}), "samples": len(tasks)},
    }


def dataset_info(m: dict) -> DatasetInfo:
    """What texrel reads of a manifest ``m`` (texrel's ``dataset_info.json``):
    the generator, its arguments and versions; the seed; the effects off; and
    the design, every argument but those and the input paths (with the
    ``sensors`` written, when not every one)."""
    config = m["config"]
    design = {k: v for k, v in config.items() if k not in ("effects_off", "scene", "objects")}
    made_by = {"tool": "texrel-sim", **{k: m[k] for k in ("generator", "config", "versions")}}
    return DatasetInfo(made_by, config["seed"], tuple(config["effects_off"]), design)


def _identity(m: dict) -> dict:
    """What must match for a re-run to continue a dataset: everything but the
    input paths (their contents are hashed), as JSON would hold it."""
    m = json.loads(json.dumps(m))
    m["config"].pop("scene"), m["config"].pop("objects")
    return m


def prepare(out: Path, wanted: dict, overwrite: bool) -> None:
    """Make ``out`` ready for the dataset ``wanted`` describes (its manifest)."""
    target = out / MANIFEST
    if target.exists():
        if _identity(read_json(target)) != _identity(wanted):
            if not overwrite:
                raise TexrelError(
                    f"{out}: holds a dataset made with other arguments; "
                    "use --overwrite to replace it"
                )
            shutil.rmtree(out)
    elif out.exists() and any(out.iterdir()) and not overwrite:
        raise TexrelError(f"{out}: not empty and not a texrel dataset; use --overwrite")
    elif out.exists() and overwrite:
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    write_json(target, wanted)
    write_dataset_info(out, dataset_info(wanted))


ASSEMBLED = ("scene_camera_", "scene_gt_")  # scene files built from the samples' entries


def merge_shards(shards, out, overwrite: bool = False) -> dict:
    """Join shard folders of one dataset into ``out``: the files one run makes.

    Parameters
    ----------
    shards : sequence of str or Path
        Folders made by :func:`sim.generate.run.generate` with ``shard=(i, n)`` for one config.
    out : str or Path
        The merged dataset (created; refused if it holds another dataset,
        unless ``overwrite``).
    overwrite : bool

    Returns
    -------
    dict of counts: ``samples`` (in the merged folder), ``missing`` (of the
    plan, still to make: re-run ``generate`` on ``out``), ``scenes``.
    """
    shards, out = [Path(f) for f in shards], Path(out)
    if not shards:
        raise TexrelError("merge-shards needs at least one shard folder")
    manifests = [read_json(f / MANIFEST) for f in shards]
    for f, m in zip(shards[1:], manifests[1:], strict=True):
        if _identity(m) != _identity(manifests[0]):
            raise TexrelError(f"{f}: a shard of another dataset than {shards[0]}")
    if any(f.resolve() == out.resolve() for f in shards):
        raise TexrelError(f"{out}: is one of the shards; merge into a new folder")
    files: dict[Path, Path] = {}
    for f in shards:
        for path in sorted(f.rglob("*")):
            rel = path.relative_to(f)
            skip = rel.name in (MANIFEST, DATASET_INFO) or rel.name.startswith(ASSEMBLED)
            if not path.is_file() or skip:
                continue
            if rel in files and files[rel].read_bytes() != path.read_bytes():
                raise TexrelError(f"{path}: differs from {files[rel]}")
            files.setdefault(rel, path)
    prepare(out, manifests[0], overwrite)
    entries = [r for r in files if r.parent.name == SAMPLES]
    for rel in sorted(files, key=lambda r: r.parent.name == SAMPLES):  # entries go last
        target = out / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(files[rel], target)
    scenes = sorted({r.parent.parent for r in entries})
    for scene in scenes:
        assemble_scene(out / scene)
    total = manifests[0]["counts"]["samples"]
    return {"samples": len(entries), "missing": total - len(entries), "scenes": len(scenes)}
