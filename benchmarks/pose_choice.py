"""How well the cheap round predicts the pose that the full search chooses;
prints JSON figures.

On dev tables (a dataset of tables or a folder of them, one per layout) and
each segmentation, every recognised cluster that the open-set rule keeps and
whose object is recognised right is posed as ``texrel.pose.estimate`` poses
it, every hypothesis refined to the end. For each cluster: the rank, under
the fit after the coarse ICP round (the cheap score that
``texrel.registration.align_all`` chooses by) and under the resting turn's
score, of the hypothesis the full search chooses; and, for each rule of a grid
(a margin below the best cheap score, at most so many hypotheses), whether
the pose it chooses is right (ADD(-S) below 0.1 of the diameter, as
``texrel experiment robustness`` judges it) and how many fine rounds it
runs. Finally ``estimate`` itself, with the default rule and with every
hypothesis refined, counts its right poses on the same tables.

Without ``--data`` and ``--model`` a small dev set is generated and trained
on (objects 1-20, 3 samples each (one per preset, seed 3), and 2 tables of
3-5 of them plus 2 distractors per layout, seed 7); the figures of
docs/pose.md come from 5 tables per layout and 6 samples per object.

    python benchmarks/pose_choice.py [--data DEV --model MODEL]
"""

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np
from common import ROOT

from sim.generate.plan import GenerateConfig
from sim.generate.run import generate
from texrel.camera import invert_pose
from texrel.clouds import to_open3d
from texrel.dataset import BopDataset
from texrel.defaults import POSE_INLIER, POSE_REFINE_MARGIN, POSE_REFINE_MOST, POSE_SCORE_POINTS
from texrel.front_end import Settings, signature, table_objects
from texrel.harness.pose_eval import match
from texrel.metrics import pose_errors
from texrel.pose import estimate
from texrel.pose_targets import alignment_targets
from texrel.recognize import load_model
from texrel.registration import _chosen, _first_round, _fits, _last_round, _starts, _winner
from texrel.training import extract_features, train

MARGINS = (0.0, 0.02, 0.05, 0.1, 0.2, None)
MOSTS = (1, 2, 3, 4, None)


def _small_dev_set(folder: Path):
    """Dev tables of seed 7 (2 per layout) and a model of objects 1-20 (3 samples each)."""
    scene = str(ROOT / "scenes" / "workcell.toml")
    objects = str(ROOT / "scenes" / "objects100.toml")
    presets, subset = ("standard", "dark", "bright"), tuple(range(1, 21))
    single = GenerateConfig(scene, objects, "objects", 3, presets, samples=3, subset=subset)
    generate(single, folder / "d", log=lambda _: None)
    for layout in ("separated", "touching", "occluding", "pile"):
        kind = {"tables": 2, "per_table": (3, 5), "layout": layout, "distractors": 2}
        tables = GenerateConfig(scene, objects, "tables", 7, presets, subset=subset, **kind)
        generate(tables, folder / "dev" / layout, log=lambda _: None)
    feats = extract_features(BopDataset(folder / "d", "train"), Settings(), keep_clouds=True)
    return folder / "dev", train(
        feats["X"], feats["y"], Settings(), 0, feats["clouds"], feats["poses"]
    )


def _datasets(path: Path) -> list[tuple[str, BopDataset]]:
    if (path / "test").is_dir():
        return [(path.name, BopDataset(path, "test"))]
    return [
        (p.name, BopDataset(p, "test")) for p in sorted(path.iterdir()) if (p / "test").is_dir()
    ]


def _turn_scores(cloud, targets, pool, prepared, seed=0) -> np.ndarray:
    """Each pool entry's resting-turn score (the probe's fit before ICP)."""
    rng = np.random.default_rng(seed)
    probe = cloud.pts[rng.choice(len(cloud), min(POSE_SCORE_POINTS, len(cloud)), replace=False)]
    return np.array([_fits(prepared[m][1], probe, invert_pose(T)[None])[0] for m, T in pool])


def _rank(scores: np.ndarray, k: int) -> int:
    """1-based rank of entry ``k`` (ties ranked in its favour)."""
    return int((scores > scores[k]).sum()) + 1


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, help="dev tables")
    parser.add_argument("--model", type=Path, help="model with pose references")
    parser.add_argument("--segmentation", default="euclidean,regions")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        if args.data and args.model:
            data, model = args.data, load_model(args.model)
        else:
            data, model = _small_dev_set(Path(tmp))
        print(json.dumps(_measure(data, model, args.segmentation.split(",")), indent=2))


def _measure(path: Path, model, segmentations: list) -> dict:
    refs = model.references
    rules = [(m, k) for m in MARGINS for k in MOSTS if m is not None or k is None]
    right = {f"{m}/{k}": 0 for m, k in rules}
    runs = {f"{m}/{k}": 0 for m, k in rules}
    ranks_cheap, ranks_turn, pool_sizes = [], [], []
    estimated = {"default": 0, "every_hypothesis": 0}
    clusters = 0
    for group, data in _datasets(path):
        infos = data.models_info()
        meshes = {}
        for scene_id in data.scene_ids():
            for im_id in data.image_ids(scene_id):
                sample = data.read(scene_id, im_id)
                for seg in segmentations:
                    searches = {
                        "every_hypothesis": (None, None),
                        "default": (POSE_REFINE_MARGIN, POSE_REFINE_MOST),
                    }
                    found = table_objects(
                        sample.capture, model.settings, clouds=True, segmentation=seg
                    )
                    for name, refine in searches.items():
                        dets = estimate(sample.capture, model, segmentation=seg, refine=refine)
                        owners = match(dets, sample.truth.masks)
                        for det, owner, obj in zip(dets, owners, found, strict=True):
                            truth = sample.truth.objects[owner - 1] if owner else None
                            if not (truth and det.known and det.obj_id == truth.obj_id):
                                continue
                            if det.world_from_object is None:
                                continue
                            o = det.obj_id
                            if o not in meshes:
                                meshes[o] = data.model(o).pts / 1000.0
                            e = pose_errors(
                                det.world_from_object, truth.world_from_object, meshes[o], infos[o]
                            )
                            estimated[name] += bool(e["correct"])
                            if name != "every_hypothesis":
                                continue
                            clusters += 1
                            x = signature(obj.texlets, model.settings)
                            cands = alignment_targets(refs, o, x, "training")
                            targets = [(t, r, k == 0) for k, (_, t, r) in enumerate(cands)]
                            source = to_open3d(obj.cloud)
                            pool, prepared = _starts(obj.cloud, source, targets, 0)
                            moved, cheap = _first_round(source, pool, prepared)
                            turn = _turn_scores(obj.cloud, targets, pool, prepared)
                            refined = [
                                (m, _last_round(obj.cloud, source, targets[m][0], *prepared[m], T))
                                for (m, _), T in zip(pool, moved, strict=True)
                            ]
                            full = _winner(refined)
                            assert np.allclose(full[1][2], det.world_from_object)
                            k_full = next(k for k, r in enumerate(refined) if r[1] is full[1])
                            ranks_cheap.append(_rank(cheap, k_full))
                            ranks_turn.append(_rank(turn, k_full))
                            pool_sizes.append(len(pool))
                            for m, most in rules:
                                chosen = _chosen(cheap, m, most)
                                pose = _winner([refined[k] for k in chosen])[1][2]
                                e = pose_errors(pose, truth.world_from_object, meshes[o], infos[o])
                                right[f"{m}/{most}"] += bool(e["correct"])
                                runs[f"{m}/{most}"] += len(chosen)
        print(f"{group}: {clusters} clusters so far", file=sys.stderr, flush=True)

    def hist(ranks):
        values, counts = np.unique(ranks, return_counts=True)
        return {int(v): int(c) for v, c in zip(values, counts, strict=True)}

    out = {
        "clusters": clusters,
        "inlier": POSE_INLIER,
        "hypotheses_per_cluster": float(np.mean(pool_sizes)),
        "rank_of_full_choice_under_coarse_fit": hist(ranks_cheap),
        "rank_of_full_choice_under_turn_score": hist(ranks_turn),
        "right_by_rule": right,
        "fine_rounds_per_cluster_by_rule": {k: v / max(clusters, 1) for k, v in runs.items()},
        "estimate_right": estimated,
        "default_rule": [POSE_REFINE_MARGIN, POSE_REFINE_MOST],
    }
    return out


if __name__ == "__main__":
    main()
