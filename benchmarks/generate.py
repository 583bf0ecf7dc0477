"""Dataset generation speed on the default cell; prints JSON figures.

Samples per second with 1 and 2 workers (three Kinects and three stereo
pairs, raycast backend, every file written), the rate with 2 workers of a
Kinect-only set (``--sensors kinect1,kinect2,kinect3``), and the peak
resident memory of the generating process. Target: >= 2 samples/s with 2
workers for the Kinect-only set, so that a paper-size training set (100
objects x 30 samples) takes <= 25 minutes. The 1-worker run is the baseline
of the speed-up; it runs in this process, on texrel's default library
threads as the CLI does.
"""

import json
import resource
import tempfile
import time
from pathlib import Path

from sim.generate.plan import GenerateConfig
from sim.generate.run import generate
from texrel.defaults import THREADS
from texrel.workers import limit_threads

ROOT = Path(__file__).parents[1]
limit_threads(THREADS)


def rate(workers: int, samples_per_object: int, objects: tuple[int, ...], sensors=None) -> float:
    config = GenerateConfig(
        scene=str(ROOT / "scenes" / "workcell.toml"),
        objects=str(ROOT / "scenes" / "objects100.toml"),
        kind="objects",
        seed=0,
        lighting=("standard", "dark", "bright"),
        samples=samples_per_object,
        subset=objects,
        sensors=sensors,
    )
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        counts = generate(config, Path(tmp) / "data", workers=workers, log=lambda _: None)
        return counts["samples"] / (time.perf_counter() - t0)


def main():
    objects = (1, 4, 52, 60, 70, 75)
    one = rate(1, 3, objects)
    rss_small = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    one_more = rate(1, 6, objects)  # twice the samples in the same process
    rss_large = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    two = rate(2, 6, objects)
    kinects = rate(2, 6, objects, ("kinect1", "kinect2", "kinect3"))
    print(
        json.dumps(
            {
                "samples_per_s_1_worker": round(max(one, one_more), 3),
                "samples_per_s_2_workers": round(two, 3),
                "speedup_2_over_1": round(two / max(one, one_more), 2),
                "kinects_only_samples_per_s_2_workers": round(kinects, 3),
                "kinects_only_over_full": round(kinects / two, 2),
                "peak_rss_mb_after_18_samples": round(rss_small),
                "peak_rss_mb_after_36_more": round(rss_large),
                "paper_set_minutes_at_2_workers": round(3000 / two / 60, 1),
                "kinects_only_paper_set_minutes": round(3000 / kinects / 60, 1),
                "target_samples_per_s": 2.0,
            }
        )
    )


if __name__ == "__main__":
    main()
