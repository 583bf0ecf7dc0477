"""Pose estimation speed per object and stage; prints JSON figures.

For every table of a dataset and both model sources: seconds per object of
each stage of ``texrel.pose.estimate`` (segmentation and texlets shared out
over the table's clusters, recognition, nearest training sample, hypotheses
(RANSAC and the resting turns), ICP), their median and p95, and the median
total. Target: median <= 100 ms per object (the
paper: < 500 ms). Reading the tables from disk is the baseline; so, for the
ICP stage, is the search that refines every hypothesis to the end
(``refine=(None, None)``, the search before 2026-12-24), run in turns with the
default one (``--rounds`` of each) on the same tables in the same process.

Without ``--data`` and ``--model`` a small set is generated and trained on
(objects 1-20, 3 samples each (one per preset), and 4 tables of 3-6 of them).

    python benchmarks/pose.py [--data TABLES --model MODEL] [--rounds 2]
"""

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
from common import ROOT

from sim.generate.plan import GenerateConfig
from sim.generate.run import generate
from texrel.dataset import BopDataset
from texrel.defaults import POSE_REFINE_MARGIN, POSE_REFINE_MOST
from texrel.front_end import Settings
from texrel.pose import STAGES, estimate
from texrel.pose_targets import SOURCES, mesh_cloud
from texrel.recognize import load_model
from texrel.training import extract_features, train


def _small_set(folder: Path):
    scene = str(ROOT / "scenes" / "workcell.toml")
    objects = str(ROOT / "scenes" / "objects100.toml")
    presets = ("standard", "dark", "bright")
    subset = tuple(range(1, 21))
    single = GenerateConfig(scene, objects, "objects", 0, presets, samples=3, subset=subset)
    generate(single, folder / "d", log=lambda _: None)
    tables = GenerateConfig(scene, objects, "tables", 1, presets, tables=4, subset=subset)
    generate(tables, folder / "t", log=lambda _: None)
    feats = extract_features(BopDataset(folder / "d", "train"), Settings(), keep_clouds=True)
    model = train(feats["X"], feats["y"], Settings(), 0, feats["clouds"], feats["poses"])
    return BopDataset(folder / "t", "test"), model


def _stats(values) -> dict:
    values = np.asarray(values)
    return {"median": float(np.median(values)), "p95": float(np.percentile(values, 95))}


def _figures(per_object: list, read: float) -> dict:
    totals = [sum(d.values()) for d in per_object]
    return {
        "objects": len(per_object),
        **{stage: _stats([d[stage] for d in per_object]) for stage in STAGES},
        "total": _stats(totals),
        "total_over_read": float(np.median(totals) / read),
        "meets_100ms": bool(np.median(totals) <= 0.100),
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, help="dataset of tables")
    parser.add_argument("--model", type=Path, help="model with pose references")
    parser.add_argument("--rounds", type=int, default=2, help="turns of each search")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        if args.data and args.model:
            data, model = BopDataset(args.data, "test"), load_model(args.model)
        else:
            data, model = _small_set(Path(tmp))
        samples = [data.read(s, i) for s in data.scene_ids() for i in data.image_ids(s)]
        t0 = time.perf_counter()
        for s in samples:
            data.read(s.scene_id, s.im_id)
        read = (time.perf_counter() - t0) / len(samples)
        known = {int(o) for o in model.classes}
        meshes = {o: mesh_cloud(data.model(o)) for o in data.models_info() if o in known}
        estimate(samples[0].capture, model)  # compile the relation kernels
        out = {"tables": len(samples), "read_seconds_per_table": read}
        searches = {
            "every_hypothesis": (None, None),
            "default": (POSE_REFINE_MARGIN, POSE_REFINE_MOST),
        }
        for source in SOURCES:
            per_object = {name: [] for name in searches}
            for _ in range(args.rounds):
                for name, refine in searches.items():
                    for s in samples:
                        for det in estimate(s.capture, model, source, meshes, refine=refine):
                            if det.obj_id is not None:
                                per_object[name].append(det.seconds)
            out[source] = {name: _figures(rows, read) for name, rows in per_object.items()}
            medians = [out[source][name]["total"]["median"] for name in searches]
            out[source]["default_over_every_hypothesis"] = medians[1] / medians[0]
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
