"""``dataset_info.json``, what made a dataset (texrel's extension of BOP).

It lies at the dataset's root: ``made_by`` (any JSON object: the tool, its
settings and versions; reports quote it, and its hash tells two datasets
apart), ``seed`` (the random seed of its samples, or null: two datasets of
one seed share samples, so a validation refuses to be reported on one made
from its own seed), ``effects_off`` (the names of the sensor effects
switched off) and ``design`` (any JSON object: the counts and seeds; the
variants of one realism study differ in ``effects_off`` alone). A dataset
without it is plain BOP (:mod:`texrel.bop`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from texrel.bop import read_json, write_json
from texrel.errors import TexrelError

__all__ = ["DATASET_INFO", "DatasetInfo", "read_dataset_info", "write_dataset_info"]

DATASET_INFO = "dataset_info.json"


@dataclass(frozen=True)
class DatasetInfo:
    """``dataset_info.json``: what made a dataset (texrel's BOP extension)."""

    made_by: dict
    seed: int | None = None
    effects_off: tuple[str, ...] = ()
    design: dict | None = None


def write_dataset_info(root, info: DatasetInfo) -> None:
    """Write ``ROOT/dataset_info.json``."""
    write_json(
        Path(root) / DATASET_INFO,
        {
            "made_by": info.made_by,
            "seed": info.seed,
            "effects_off": list(info.effects_off),
            "design": info.design,
        },
    )


def read_dataset_info(root) -> DatasetInfo | None:
    """``ROOT/dataset_info.json``, or None when the dataset has none; a
    malformed file raises TexrelError naming the file and key."""
    path = Path(root) / DATASET_INFO
    if not path.exists():
        return None
    raw = read_json(path)
    checks = {
        "made_by": lambda v: isinstance(v, dict),
        "seed": lambda v: v is None or (isinstance(v, int) and not isinstance(v, bool)),
        "effects_off": lambda v: isinstance(v, list) and all(isinstance(e, str) for e in v),
        "design": lambda v: v is None or isinstance(v, dict),
    }
    if not isinstance(raw, dict):
        raise TexrelError(f"{path}: must be a JSON object")
    unknown = sorted(set(raw) - set(checks))
    if unknown:
        raise TexrelError(f"{path}: {unknown[0]}: unknown key; known: {sorted(checks)}")
    for key, ok in checks.items():
        if key in raw and not ok(raw[key]):
            raise TexrelError(f"{path}: {key}: not a valid value, got {raw[key]!r}")
    if "made_by" not in raw:
        raise TexrelError(f"{path}: made_by: missing")
    return DatasetInfo(
        raw["made_by"], raw.get("seed"), tuple(raw.get("effects_off", ())), raw.get("design")
    )
