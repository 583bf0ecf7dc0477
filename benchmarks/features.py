"""Feature extraction speed; prints JSON figures.

Per 3-view object of a generated sample, the stages of
``texrel.front_end.describe`` as it runs them: the library functions it
calls (segmentation, texlets, the colour calibration with its occluded
patches, fusion, the signature) are wrapped with timers for the call, and
what remains of ``describe`` (undistortion, the views and their points) is
the read stage; the forest's vote is timed after it. Relation throughput:
pairs per second of the default signature for 500, 1000, 2000 and 4000
texlets on one core (the default thread), the median of ``CALLS`` calls on
one set of random texlets, and the exponent of time against texlet count (2
for all pairs); the baseline is the pairwise kernel binning every histogram
of the signature, colour ones included, over every pair (the path the sorted
colour counting replaced), in the same run. Capture to label is also timed
whole, without the timers, as a user calls it. Targets:
<= 60 ms per 3-view object, capture to label; >= 100 million relation pairs
per second on one core. A texlet-free pass over the same samples (reading
them) is the baseline of the per-object time.
"""

import contextlib
import json
import tempfile
import time
from pathlib import Path

import numpy as np
from common import median_time, objects_config

import texrel.front_end as front_end
from sim.generate.run import generate
from texrel.dataset import BopDataset
from texrel.features import DEFAULT
from texrel.front_end import Settings, describe
from texrel.relations import _colours, _pairwise
from texrel.training import extract_features, train

CALLS = 21  # timed calls per texlet count: the median of 3 moved by up to 1.5x between runs

# stage -> the functions of texrel.front_end that make it up
STAGES = {
    "segmentation": ("segment",),
    "texlets": ("extract",),
    "calibration": ("view_calibration", "patches_in_frame", "correct_colours"),
    "fusion": ("fuse",),
    "relations_histograms": ("signature",),
}


@contextlib.contextmanager
def stage_timers():
    """Wrap the functions of ``STAGES`` in ``texrel.front_end`` with timers;
    yields the dict stage -> seconds spent, summed over calls. A call's time
    excludes that of the wrapped calls it makes (the calibration's colour
    correction runs inside fusion), so the stages add up to the whole."""
    spent = dict.fromkeys(STAGES, 0.0)
    inner = []  # per open call, the seconds of the wrapped calls inside it
    saved = {}

    def timed(stage, fn):
        def call(*args, **kwargs):
            inner.append(0.0)
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                total = time.perf_counter() - t0
                spent[stage] += total - inner.pop()
                if inner:
                    inner[-1] += total

        return call

    for stage, names in STAGES.items():
        for name in names:
            saved[name] = getattr(front_end, name)
            setattr(front_end, name, timed(stage, saved[name]))
    try:
        yield spent
    finally:
        for name, fn in saved.items():
            setattr(front_end, name, fn)


def stages(sample, settings):
    """The signature of a sample's object, its texlet count and the seconds
    of each stage of :func:`texrel.front_end.describe` (``STAGES`` + "read")."""
    with stage_timers() as spent:
        t0 = time.perf_counter()
        x = describe(sample.capture, settings)
        whole = time.perf_counter() - t0
    n = len(front_end.texlets_of(sample.capture, settings))
    return x, n, {"read": whole - sum(spent.values()), **spent}


def main():
    config = objects_config((1, 4, 52, 60, 70, 75), 3)
    with tempfile.TemporaryDirectory() as tmp:
        generate(config, Path(tmp) / "d", log=lambda _: None)
        data = BopDataset(Path(tmp) / "d", "train")
        samples = list(data)
        feats = extract_features(data, Settings())
        model = train(feats["X"], feats["y"], Settings())
        settings = Settings()
        stages(samples[0], settings)  # compile
        times, counts, whole = [], [], []
        for s in samples:
            x, n, t = stages(s, settings)
            t0 = time.perf_counter()
            model.votes(x[None])
            times.append({**t, "prediction": time.perf_counter() - t0})
            counts.append(n)
            t0 = time.perf_counter()
            model.classify(describe(s.capture, settings))
            whole.append(time.perf_counter() - t0)
        base = median_time(lambda: [data.read(s.scene_id, s.im_id) for s in samples[:3]], 3) / 3
    med = {k: float(np.median([t[k] for t in times])) for k in times[0]}
    rng = np.random.default_rng(0)
    rates, paired, sizes, secs = {}, {}, (500, 1000, 2000, 4000), []
    groups = DEFAULT.groups()
    for n in sizes:
        pts = rng.normal(size=(n, 3)) * 0.05
        nrm = rng.normal(size=(n, 3))
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        rgb = rng.random((n, 3))
        DEFAULT.signature(pts, nrm, rgb)
        t = median_time(lambda p=pts, q=nrm, c=rgb: DEFAULT.signature(p, q, c), CALLS)
        secs.append(t)
        rates[str(n)] = round(n * (n - 1) / 2 / t)
        t = median_time(
            lambda p=pts, q=nrm, c=rgb: _pairwise(p, q, _colours(c), groups, None), CALLS
        )
        paired[str(n)] = round(n * (n - 1) / 2 / t)
    exponent = float(np.polyfit(np.log(sizes), np.log(secs), 1)[0])
    print(
        json.dumps(
            {
                "texlets_per_object_median": int(np.median(counts)),
                **{f"{k}_ms": round(v * 1000, 2) for k, v in med.items()},
                "total_ms_per_object": round(sum(med.values()) * 1000, 1),
                "capture_to_label_ms": round(float(np.median(whole)) * 1000, 1),
                "baseline_read_sample_ms": round(base * 1000, 1),
                "relation_pairs_per_s_one_core": rates,
                "baseline_every_pair_kernel_pairs_per_s": paired,
                "speedup_over_every_pair_kernel": {
                    k: round(rates[k] / paired[k], 2) for k in rates
                },
                "scaling_exponent": round(exponent, 2),
                "target_ms_per_object": 60,
                "target_pairs_per_s": 100_000_000,
            }
        )
    )


if __name__ == "__main__":
    main()
