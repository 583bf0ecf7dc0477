"""Feature extraction speed; prints JSON figures.

Per 3-view object of a generated sample: colour calibration, segmentation
and texlets, relations + histograms, and prediction with a trained model.
Relation throughput: pairs per second of the default signature for 500,
1000, 2000 and 4000 texlets on one core (the default thread), and the
exponent of time against texlet count (2 for all pairs); the baseline is
the pairwise kernel binning every histogram of the signature, colour ones
included, over every pair (the path the sorted colour counting replaced),
in the same run. Capture to label is also timed whole, as a user calls it:
``describe`` (undistortion, segmentation, texlets, calibration, signature)
and the forest's vote. Targets: <= 60 ms per 3-view
object, capture to label; >= 100 million relation pairs per second on one
core. A texlet-free pass over the same samples (reading them) is the
baseline of the per-object time.
"""

import json
import tempfile
import time
from pathlib import Path

import numpy as np
from common import median_time, objects_config

from sim.generate import generate
from texrel.colour import calibrate, read_patches
from texrel.dataset import BopDataset
from texrel.features import DEFAULT
from texrel.recognize import Settings, describe
from texrel.relations import _colours, _pairwise
from texrel.segmentation import segment
from texrel.texlets import extract, fuse
from texrel.training import extract_features, train


def stages(sample):
    """The steps of ``texrel.recognize.describe``, timed one by one."""
    capture = sample.capture
    views = capture.rgbd_views
    t0 = time.perf_counter()
    points = {v.name: v.points() for v in views}
    (cluster, *_) = segment(capture, points=points)
    parts = [extract(v, cluster.masks[v.name], points=points[v.name]) for v in views]
    t1 = time.perf_counter()
    for v, tex in zip(views, parts, strict=True):
        cal = calibrate(read_patches(v, capture.checker))
        tex.rgb[:] = np.clip(cal.correct(tex.rgb * 255.0) / 255.0, 0, 1)
    tex = fuse(parts)
    t2 = time.perf_counter()
    x = DEFAULT.signature(tex.pts, tex.normals, tex.rgb)
    t3 = time.perf_counter()
    return x, len(tex), (t2 - t1, t1 - t0, t3 - t2)


def main():
    config = objects_config((1, 4, 52, 60, 70, 75), 3)
    with tempfile.TemporaryDirectory() as tmp:
        generate(config, Path(tmp) / "d", log=lambda _: None)
        data = BopDataset(Path(tmp) / "d", "train")
        samples = list(data)
        feats = extract_features(data, Settings())
        model = train(feats["X"], feats["y"], Settings())
        stages(samples[0])  # compile
        times, counts, whole = [], [], []
        for s in samples:
            x, n, t = stages(s)
            t0 = time.perf_counter()
            model.votes(x[None])
            times.append((*t, time.perf_counter() - t0))
            counts.append(n)
            t0 = time.perf_counter()
            model.classify(describe(s.capture, Settings()))
            whole.append(time.perf_counter() - t0)
        base = median_time(lambda: [data.read(s.scene_id, s.im_id) for s in samples[:3]], 3) / 3
    med = np.median(np.array(times), axis=0)
    rng = np.random.default_rng(0)
    rates, paired, sizes, secs = {}, {}, (500, 1000, 2000, 4000), []
    groups = DEFAULT.groups()
    for n in sizes:
        pts = rng.normal(size=(n, 3)) * 0.05
        nrm = rng.normal(size=(n, 3))
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        rgb = rng.random((n, 3))
        DEFAULT.signature(pts, nrm, rgb)
        t = median_time(lambda p=pts, q=nrm, c=rgb: DEFAULT.signature(p, q, c), 3)
        secs.append(t)
        rates[str(n)] = round(n * (n - 1) / 2 / t)
        t = median_time(lambda p=pts, q=nrm, c=rgb: _pairwise(p, q, _colours(c), groups, None), 3)
        paired[str(n)] = round(n * (n - 1) / 2 / t)
    exponent = float(np.polyfit(np.log(sizes), np.log(secs), 1)[0])
    print(
        json.dumps(
            {
                "texlets_per_object_median": int(np.median(counts)),
                "calibration_ms": round(med[0] * 1000, 1),
                "segmentation_and_texlets_ms": round(med[1] * 1000, 1),
                "relations_histograms_ms": round(med[2] * 1000, 1),
                "prediction_ms": round(med[3] * 1000, 2),
                "total_ms_per_object": round(med.sum() * 1000, 1),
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
