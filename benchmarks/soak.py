"""Generation soak: memory of the worker processes over a long run; prints JSON.

Makes single-object samples of objects 1-100, ``--per-object`` each over the
``--lighting`` presets (default 12 over standard, dark and bright: 1200
samples, the paper's protocol at 12 instead of 30 samples per object), with
two workers recycled after ``--recycle`` samples, and records every
sample's worker peak resident set (``ru_maxrss``, the process's peak so
far). Target: the peak RSS of the last 100 samples
within 10 % of that of the first 100 in the same run, i.e. flat memory.
Also prints the rate (samples/s). ``--out`` keeps the dataset (e.g. to time
``texrel experiment paper`` on it).
"""

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from sim.defaults import RECYCLE_AFTER
from sim.generate.plan import GenerateConfig
from sim.generate.run import generate

ROOT = Path(__file__).parents[1]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-object", type=int, default=12, help="samples (default 12)")
    parser.add_argument("--lighting", default="standard,dark,bright")
    parser.add_argument("--recycle", type=int, default=RECYCLE_AFTER)
    parser.add_argument("--out", type=Path, help="keep the dataset here")
    args = parser.parse_args()
    lighting = tuple(args.lighting.split(","))
    if args.per_object < 2:
        parser.error(f"--per-object must be >= 2 (200 samples), got {args.per_object}")
    if args.recycle < 1:
        parser.error(f"--recycle must be >= 1, got {args.recycle}")
    config = GenerateConfig(
        scene=str(ROOT / "scenes" / "workcell.toml"),
        objects=str(ROOT / "scenes" / "objects100.toml"),
        kind="objects",
        seed=0,
        lighting=lighting,
        samples=args.per_object,
        subset=tuple(range(1, 101)),
    )
    made = []
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        generate(
            config,
            args.out or Path(tmp) / "data",
            workers=2,
            recycle=args.recycle,
            log=lambda _: None,
            on_sample=made.append,
        )
        seconds = time.perf_counter() - t0
    peak = np.array([m.peak_rss for m in made]) / 2**20
    first, last = float(peak[:100].max()), float(peak[-100:].max())
    print(
        json.dumps(
            {
                "samples": len(made),
                "recycle_after": args.recycle,
                "worker_processes": len({m.pid for m in made}),
                "peak_rss_mb_first_100": round(first, 1),
                "peak_rss_mb_last_100": round(last, 1),
                "last_over_first": round(last / first, 3),
                "peak_rss_mb_max": round(float(peak.max()), 1),
                "samples_per_s": round(len(made) / seconds, 3),
                "target_last_over_first": 1.10,
            }
        )
    )


if __name__ == "__main__":
    main()
