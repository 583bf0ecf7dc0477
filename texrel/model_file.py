"""A trained recogniser on disk.

Model files are ``.npz`` archives of plain arrays (the trees' node tables, the
classes, and the settings as JSON text), loaded with ``allow_pickle=False``:
loading one never runs code. :meth:`texrel.recognize.Model.save` and
:func:`texrel.recognize.load_model` write and read them through this module.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from texrel.bop import write_bytes
from texrel.clouds import References
from texrel.errors import TexrelError
from texrel.front_end import Settings

__all__ = ["read_model", "write_model"]


def write_model(
    path,
    settings: Settings,
    classes: np.ndarray,
    trees: list[dict],
    references: References | None = None,
) -> None:
    """Write a model's parts as an ``.npz`` of plain arrays (folders made).

    Parameters
    ----------
    path : path-like
    settings : Settings
    classes : (C,) int64
    trees : list of dict
        Each tree's node tables (:func:`texrel.voting.node_tables`).
    references : References, optional
        The pose references, stored as ``ref_*`` arrays.
    """
    arrays = {
        "settings": np.array(json.dumps(settings.to_dict())),
        "classes": classes,
    }
    for k, t in enumerate(trees):
        for key, value in t.items():
            arrays[f"tree{k:04d}_{key}"] = value
    if references is not None:
        arrays.update({f"ref_{k}": v for k, v in references.arrays().items()})
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    write_bytes(path, buffer.getvalue())


def read_model(path) -> tuple[Settings, np.ndarray, list[dict], References | None]:
    """The settings, classes, trees and references (None when absent) of a
    file written by :func:`write_model`; no code is executed.

    Raises
    ------
    TexrelError
        When the file is missing or is not a texrel model.
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            settings = Settings.from_dict(json.loads(str(data["settings"])))
            classes = data["classes"]
            count = len([k for k in data.files if k.endswith("_leaf")])
            trees = [
                {
                    key: data[f"tree{k:04d}_{key}"]
                    for key in ("left", "right", "feature", "threshold", "leaf")
                }
                for k in range(count)
            ]
            refs = {k[4:]: data[k] for k in data.files if k.startswith("ref_")}
            references = References(**refs) if refs else None
    except FileNotFoundError:
        raise TexrelError(f"{path}: missing") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise TexrelError(f"{path}: not a texrel model ({exc})") from None
    return settings, classes, trees, references
