"""BOP pose results: the CSV ``scene_id,im_id,obj_id,score,R,t,time``.

One row an object posed in an image (R row-major, t in mm, in the camera
frame of the scene's first RGBD sensor in name order, :mod:`texrel.bop`),
read and written as the BOP toolkit does (``load_bop_results``); written
atomically like every BOP file.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from texrel.bop import write_bytes
from texrel.errors import TexrelError

__all__ = ["PoseRow", "read_results", "write_results"]

RESULT_COLUMNS = ("scene_id", "im_id", "obj_id", "score", "R", "t", "time")


@dataclass(frozen=True, eq=False)
class PoseRow:
    """One row of a BOP results file: ``R`` (3, 3), ``t`` (3,) mm, camera frame."""

    scene_id: int
    im_id: int
    obj_id: int
    score: float
    R: np.ndarray
    t: np.ndarray
    time: float


def write_results(path, rows) -> None:
    """Write PoseRows as BOP's results CSV, atomically."""
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(RESULT_COLUMNS)
    for r in rows:
        R = " ".join(f"{v:.8f}" for v in np.asarray(r.R).ravel())
        t = " ".join(f"{v:.4f}" for v in np.asarray(r.t).ravel())
        writer.writerow([r.scene_id, r.im_id, r.obj_id, f"{r.score:.4f}", R, t, f"{r.time:.4f}"])
    write_bytes(path, text.getvalue().encode())


def read_results(path) -> list[PoseRow]:
    """The rows of a BOP results CSV (bop_toolkit's ``load_bop_results``)."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except FileNotFoundError:
        raise TexrelError(f"{path}: missing") from None
    reader = csv.reader(lines)
    if tuple(next(reader, ())) != RESULT_COLUMNS:
        raise TexrelError(f"{path}: the header must be {','.join(RESULT_COLUMNS)}")
    rows = []
    for n, cells in enumerate(reader, start=2):
        try:
            s, i, o, score, R, t, seconds = cells
            rows.append(
                PoseRow(
                    int(s),
                    int(i),
                    int(o),
                    float(score),
                    np.array(R.split(), np.float64).reshape(3, 3),
                    np.array(t.split(), np.float64).reshape(3),
                    float(seconds),
                )
            )
        except ValueError as exc:
            raise TexrelError(f"{path}: line {n}: bad result row ({exc})") from None
    return rows
