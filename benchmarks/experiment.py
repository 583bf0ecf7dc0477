"""Wall time of ``texrel experiment paper`` from cold and from cached
features, against the least a cold run can take; prints JSON.

Runs the command twice on one dataset: first into an empty report folder
(cold: every texlet and relation count is computed), then again into the
same folder (warm: the features come from its cache, so its stages after
``features`` are the forests: fitting, prediction and signatures from the
cached counts). The baseline is the floor of a cold run, measured in the
same process: decoding every sample's Kinect and stereo images and running
OpenCV's SGBM on its three stereo pairs (timed on an evenly spread subset in
a pool of ``--jobs`` workers, as the feature cache runs them, and scaled to
the whole dataset), plus the warm run's forests. Segmentation, texlets,
calibration and relation counts come on top of the floor. Target: <= 15
minutes (900 s) from cold features on the full benchmark (100 objects x 30
samples), with ``--jobs 2``.

Without ``--data`` a small set is generated (objects 1-6, 12 samples over the
three presets) and the experiments run with ``--quick``.

    python benchmarks/experiment.py [--data DATA [--quick]] [--out REPORT] [--jobs N] [--samples N]
"""

import argparse
import json
import tempfile
import time
from functools import lru_cache
from pathlib import Path

from common import run_experiment, small_set

from texrel.dataset import BopDataset
from texrel.front_end import SENSOR_KINDS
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


def _decode_and_sgbm(data: Path, samples: int, jobs: int) -> tuple[float, float]:
    """Wall seconds the whole dataset's decoding and SGBM take in ``jobs``
    workers, from ``samples`` of it spread evenly."""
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
    # the pool's wall time shared between the two in proportion to their work
    scale = wall * len(ids) / len(tasks) / (read + sgbm)
    return read * scale, sgbm * scale


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, help="dataset from texrel generate")
    parser.add_argument("--out", type=Path, help="new report folder (default: temporary)")
    parser.add_argument("--quick", action="store_true", help="the --quick experiments")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--samples", type=int, default=120, help="samples the floor times")
    args = parser.parse_args()
    quick = args.quick or not args.data
    with tempfile.TemporaryDirectory() as tmp:
        data = args.data or small_set(Path(tmp) / "data")
        out = args.out or Path(tmp) / "report"
        if out.exists():
            raise SystemExit(f"{out}: exists; a cold run needs a new report folder")
        cold, cold_results = run_experiment(data, out, args.jobs, quick)
        warm, warm_results = run_experiment(data, out, args.jobs, quick)
        read, sgbm = _decode_and_sgbm(data, args.samples, args.jobs)
    stages = warm_results["seconds"]
    forests = sum(v for k, v in stages.items() if k not in ("features", "total"))
    floor = read + sgbm + forests
    print(
        json.dumps(
            {
                "samples": cold_results["samples"],
                "jobs": args.jobs,
                "quick": quick,
                "cold_s": round(cold, 1),
                "warm_s": round(warm, 1),
                "cold_stages_s": {k: round(v, 1) for k, v in cold_results["seconds"].items()},
                "features_computed_cold": cold_results["features_computed"],
                "features_computed_warm": warm_results["features_computed"],
                "baseline_floor_s": round(floor, 1),
                "floor_decode_s": round(read, 1),
                "floor_sgbm_s": round(sgbm, 1),
                "floor_forests_s": round(forests, 1),
                "cold_over_floor": round(cold / floor, 2),
                "warm_over_cold": round(warm / cold, 3),
                "target_cold_s": TARGET_S,
            }
        )
    )


if __name__ == "__main__":
    main()
