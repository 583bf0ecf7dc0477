"""Feature-cache throughput with one and with two worker processes; prints JSON.

Texlets (segmentation, texlets and colour calibrations per sample) of a
small generated set, for the Kinect and the stereo sensor: samples per
second computed in the calling process (the baseline, on texrel's default
library threads) and by a pool of two workers (one library thread each, see
``texrel.workers``), and the ratio. Each pool is started
on a few samples first, so process start-up is not counted.
"""

import json
import tempfile
import time
from pathlib import Path

from common import objects_config

from sim.generate.run import generate
from texrel.dataset import BopDataset
from texrel.harness.features_cache import FeatureCache

WARM = 8  # samples each run starts on before it is timed


def rate(data: BopDataset, ids, sensor: str, jobs: int) -> float:
    with tempfile.TemporaryDirectory() as tmp, FeatureCache(tmp, data, jobs) as cache:
        cache.texlets(ids[:WARM], sensor)
        t0 = time.perf_counter()
        cache.texlets(ids[WARM:], sensor)
        return (len(ids) - WARM) / (time.perf_counter() - t0)


def main():
    with tempfile.TemporaryDirectory() as tmp:
        generate(objects_config(tuple(range(1, 9)), 6), Path(tmp) / "d", log=lambda _: None)
        data = BopDataset(Path(tmp) / "d", "train")
        ids = [(s, i) for s in data.scene_ids() for i in data.image_ids(s)]
        out = {}
        for sensor in ("kinect", "stereo"):
            one, two = (rate(data, ids, sensor, jobs) for jobs in (1, 2))
            out[sensor] = {
                "samples_per_s_1_process": round(one, 2),
                "samples_per_s_2_workers": round(two, 2),
                "speedup": round(two / one, 2),
            }
    print(json.dumps({"samples_timed": len(ids) - WARM, **out}))


if __name__ == "__main__":
    main()
