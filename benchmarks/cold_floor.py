"""The least a cold full experiment can take on this machine; prints JSON.

A cold ``texrel experiment paper`` must at least decode every sample's
Kinect and stereo images, run OpenCV's SGBM on every sample's three stereo
pairs, and fit the forests of every figure. This times the first two on an
evenly spread subset of a dataset, in a pool of ``--jobs`` workers as the
feature cache runs them, and scales them to the whole dataset. The forests
are taken from a finished report: its stages after ``features`` (forest
fitting and prediction, signatures from the cached counts). The sum is a
floor: segmentation, texlets, calibration and relation counts come on top.

The baseline is the issue's target for the cold experiment (1200 s); the
ratio says how far the floor alone is from it.

    python benchmarks/cold_floor.py --data DATA --report REPORT [--samples N] [--jobs N]
"""

import argparse
import json
import time
from pathlib import Path

from texrel.dataset import BopDataset
from texrel.recognize import SENSOR_KINDS
from texrel.stereo import sgbm_depth
from texrel.workers import process_pool

TARGET_S = 1200.0


def _costs(job) -> tuple[float, float]:
    """Seconds to read one sample's Kinect and stereo images, and its SGBM."""
    root, scene_id, im_id = job
    t0 = time.perf_counter()
    sample = BopDataset(root, "train").read(
        scene_id, im_id, SENSOR_KINDS["kinect"] + SENSOR_KINDS["stereo"], masks=False
    )
    t1 = time.perf_counter()
    for left, right in sample.capture.stereo_pairs().values():
        sgbm_depth(left, right)
    return t1 - t0, time.perf_counter() - t1


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True, help="the full benchmark")
    parser.add_argument("--report", type=Path, required=True, help="a finished experiment")
    parser.add_argument("--samples", type=int, default=120, help="samples timed")
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    seconds = json.loads((args.report / "results.json").read_text())["seconds"]
    dataset = BopDataset(args.data, "train")
    ids = [(s, i) for s in dataset.scene_ids() for i in dataset.image_ids(s)]
    step = max(1, len(ids) // args.samples)
    jobs = [(str(args.data), s, i) for s, i in ids[::step][: args.samples]]
    with process_pool(args.jobs) as pool:
        list(pool.map(_costs, jobs[: 2 * args.jobs]))  # workers started and warm
        t0 = time.perf_counter()
        costs = list(pool.map(_costs, jobs))
        wall = time.perf_counter() - t0
    read = sum(c[0] for c in costs)
    sgbm = sum(c[1] for c in costs)
    scale = len(ids) / len(jobs)
    # the pool's wall time shared between the two in proportion to their work
    read_s, sgbm_s = (wall * scale * part / (read + sgbm) for part in (read, sgbm))
    forests_s = sum(v for k, v in seconds.items() if k not in ("features", "total"))
    floor = read_s + sgbm_s + forests_s
    print(
        json.dumps(
            {
                "samples": len(ids),
                "samples_timed": len(jobs),
                "jobs": args.jobs,
                "read_per_sample_s": round(read / len(jobs), 4),
                "sgbm_per_sample_s": round(sgbm / len(jobs), 4),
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


if __name__ == "__main__":
    main()
