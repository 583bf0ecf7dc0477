"""Dataset generation speed on the default cell; prints JSON figures.

Samples per second with 1 and 2 workers (three Kinects and three stereo
pairs, raycast backend, every file written), the rate with 2 workers of a
Kinect-only set (``--sensors kinect1,kinect2,kinect3``), and the peak
resident memory of the generating process. Target: >= 2 samples/s with 2
workers for the Kinect-only set, so that a paper-size training set (100
objects x 30 samples) takes <= 25 minutes. The rates are given over the
whole run (36 samples, the start-up included: checking the inputs,
calibrating, starting the workers) and steady, from the first sample made
to the last, the rate of a long run (whose workers are still restarted
every ``--recycle`` samples). The 1-worker run is the baseline
of the speed-up; it runs in this process, on texrel's default library
threads as the CLI does, its captures' cameras at once on the process's
task threads (a pool's workers run one at a time).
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


def rate(workers: int, samples_per_object: int, objects: tuple[int, ...], sensors=None):
    """Samples/s of a whole run (start-up included) and steady (from the first
    sample made to the last), and the seconds from the start to the first."""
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
    made = []
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        counts = generate(
            config,
            Path(tmp) / "data",
            workers=workers,
            log=lambda _: None,
            on_sample=lambda _: made.append(time.perf_counter()),
        )
        whole = counts["samples"] / (time.perf_counter() - t0)
    return whole, (len(made) - 1) / (made[-1] - made[0]), made[0] - t0


def main():
    objects = (1, 4, 52, 60, 70, 75)
    one, _, _ = rate(1, 3, objects)
    rss_small = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    one_more, _, _ = rate(1, 6, objects)  # twice the samples in the same process
    rss_large = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    two, two_steady, two_start = rate(2, 6, objects)
    kinects, kinects_steady, kinects_start = rate(2, 6, objects, ("kinect1", "kinect2", "kinect3"))
    print(
        json.dumps(
            {
                "samples_per_s_1_worker": round(max(one, one_more), 3),
                "samples_per_s_2_workers": round(two, 3),
                "speedup_2_over_1": round(two / max(one, one_more), 2),
                "steady_samples_per_s_2_workers": round(two_steady, 3),
                "seconds_to_first_sample_2_workers": round(two_start, 1),
                "kinects_only_samples_per_s_2_workers": round(kinects, 3),
                "kinects_only_steady_samples_per_s_2_workers": round(kinects_steady, 3),
                "kinects_only_seconds_to_first_sample": round(kinects_start, 1),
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
