"""The least a cold full experiment can take on this machine; prints JSON.

A cold ``texrel experiment paper`` must at least decode every sample's
Kinect and stereo images, run OpenCV's SGBM on every sample's three stereo
pairs, and fit the forests of every figure. This times the first two on an
evenly spread subset of a dataset, in a pool of ``--jobs`` workers as the
feature cache runs them, and scales them to the whole dataset. The forests
are taken from a finished report: its stages after ``features`` (forest
fitting and prediction, signatures from the cached counts). The sum is a
floor: segmentation, texlets, calibration and relation counts come on top.

The baseline is the target for the cold experiment (900 s, 15 min); the
ratio says how far the floor alone is from it.

Without ``--data`` a small set is generated (objects 1-6, 12 samples over the
three presets); without ``--report`` the experiment is run on the data first
(``--quick`` on the small set) and its forest seconds are taken.

    python benchmarks/cold_floor.py [--data DATA] [--report REPORT] [--samples N] [--jobs N]
"""

import argparse
import json
import tempfile
import time
from functools import lru_cache
from pathlib import Path

from common import run_experiment, small_set

from texrel.dataset import BopDataset
from texrel.recognize import SENSOR_KINDS
from texrel.stereo import sgbm_depth
from texrel.workers import process_pool

TARGET_S = 900.0


@lru_cache(maxsize=1)
def _dataset(root: str) -> BopDataset:
    """One dataset object per worker, as the feature cache keeps."""
    return BopDataset(root, "train")


def _costs(job) -> tuple[float, float]:
    """Seconds to read one sample's Kinect and stereo images, and its SGBM."""
    root, scene_id, im_id = job
    t0 = time.perf_counter()
    sample = _dataset(root).read(
        scene_id, im_id, SENSOR_KINDS["kinect"] + SENSOR_KINDS["stereo"], masks=False
    )
    t1 = time.perf_counter()
    for left, right in sample.capture.stereo_pairs().values():
        sgbm_depth(left, right)
    return t1 - t0, time.perf_counter() - t1


def _floor(data: Path, seconds: dict, samples: int, jobs: int) -> None:
    """Time ``samples`` of ``data`` in ``jobs`` workers; print the floor as JSON."""
    dataset = BopDataset(data, "train")
    ids = [(s, i) for s in dataset.scene_ids() for i in dataset.image_ids(s)]
    step = max(1, len(ids) // samples)
    tasks = [(str(data), s, i) for s, i in ids[::step][:samples]]
    with process_pool(jobs) as pool:
        list(pool.map(_costs, tasks[: 2 * jobs]))  # workers started and warm
        t0 = time.perf_counter()
        costs = list(pool.map(_costs, tasks))
        wall = time.perf_counter() - t0
    read = sum(c[0] for c in costs)
    sgbm = sum(c[1] for c in costs)
    scale = len(ids) / len(tasks)
    # the pool's wall time shared between the two in proportion to their work
    read_s, sgbm_s = (wall * scale * part / (read + sgbm) for part in (read, sgbm))
    forests_s = sum(v for k, v in seconds.items() if k not in ("features", "total"))
    floor = read_s + sgbm_s + forests_s
    print(
        json.dumps(
            {
                "samples": len(ids),
                "samples_timed": len(tasks),
                "jobs": jobs,
                "read_per_sample_s": round(read / len(tasks), 4),
                "sgbm_per_sample_s": round(sgbm / len(tasks), 4),
                "read_all_s": round(read_s, 1),
                "sgbm_all_s": round(sgbm_s, 1),
                "forests_s": round(forests_s, 1),
                "floor_s": round(floor, 1),
                "report_total_s": round(seconds["total"], 1),
                "target_s": TARGET_S,
                "floor_over_target": round(floor / TARGET_S, 2),
            }
        )
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, help="dataset from texrel generate")
    parser.add_argument("--report", type=Path, help="a finished experiment on it")
    parser.add_argument("--samples", type=int, default=120, help="samples timed")
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        data = args.data or small_set(Path(tmp) / "data")
        report = args.report or Path(tmp) / "report"
        if not (report / "results.json").exists():
            run_experiment(data, report, args.jobs, quick=args.data is None)
        seconds = json.loads((report / "results.json").read_text())["seconds"]
        _floor(data, seconds, args.samples, args.jobs)


if __name__ == "__main__":
    main()
