"""Wall time of ``texrel experiment paper`` from cold and from cached features; prints JSON.

Runs the command twice on one dataset: first into an empty report folder
(cold: every texlet and relation count is computed), then again into the
same folder (warm: the features come from its cache). The baseline is one
pass reading every sample's Kinect and stereo images from disk in the same
process, the least a cold run must do. Target: <= 15 minutes (900 s) from
cold features on the full benchmark (100 objects x 30 samples), with
``--jobs 2``.

Without ``--data`` a small set is generated (objects 1-6, 12 samples over the
three presets) and the experiments run with ``--quick``.

    python benchmarks/experiment.py [--data DATA [--quick]] [--out REPORT] [--jobs N]
"""

import argparse
import json
import tempfile
import time
from pathlib import Path

from common import run_experiment, small_set

from texrel.dataset import BopDataset
from texrel.recognize import SENSOR_KINDS


def _read_all(data: Path) -> float:
    dataset = BopDataset(data, "train")
    kinds = SENSOR_KINDS["kinect"] + SENSOR_KINDS["stereo"]
    t0 = time.perf_counter()
    for scene_id in dataset.scene_ids():
        for im_id in dataset.image_ids(scene_id):
            dataset.read(scene_id, im_id, kinds, masks=False)
    return time.perf_counter() - t0


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, help="dataset from texrel generate")
    parser.add_argument("--out", type=Path, help="new report folder (default: temporary)")
    parser.add_argument("--quick", action="store_true", help="the --quick experiments")
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    quick = args.quick or not args.data
    with tempfile.TemporaryDirectory() as tmp:
        data = args.data or small_set(Path(tmp) / "data")
        out = args.out or Path(tmp) / "report"
        if out.exists():
            raise SystemExit(f"{out}: exists; a cold run needs a new report folder")
        cold, cold_results = run_experiment(data, out, args.jobs, quick)
        warm, warm_results = run_experiment(data, out, args.jobs, quick)
        read = _read_all(data)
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
                "read_all_samples_s": round(read, 1),
                "cold_over_read": round(cold / read, 2),
                "warm_over_cold": round(warm / cold, 3),
                "target_cold_s": 900,
            }
        )
    )


if __name__ == "__main__":
    main()
