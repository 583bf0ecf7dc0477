"""What each sensor effect costs: the same experiment on datasets that differ in one effect.

A realism folder holds one variant per sub-folder, each made from the same
cell, object set, seeds and counts: ``<variant>/objects`` (single objects,
``texrel generate``) and, optionally, ``<variant>/tables`` (multi-object
tables, ``texrel generate-tables``). ``all`` has every effect on; each other
variant is named after what it switches off (``no_calibration_error`` for
``texrel generate --off calibration_error``, and so on). Per variant:

- recognition under the §IV-B protocol (train on the other presets, test on
  the held-out one, each in turn, over the plan's seeds), in the paper's
  configuration (its signature, eqs. 1-2, a forest of depth 10) and in the
  default one (Kinect views; stereo is in the paper report);
- pose on the tables (§V): a model trained on every single-object sample of
  the variant recognises and poses each table object; recognition, ADD(-S)
  recall, the BOP average recall and the median errors, as ``texrel pose``
  reports them.

The figures are compared with ``all`` and written to ``realism.json``,
``realism.md`` and ``realism.png``.
"""

from __future__ import annotations

import time
from pathlib import Path

from texrel.bop import write_json
from texrel.dataset import BopDataset
from texrel.dataset_info import read_dataset_info
from texrel.defaults import FOREST_MAX_DEPTH, FOREST_PAPER_DEPTH
from texrel.errors import TexrelError
from texrel.front_end import Settings
from texrel.harness.features_cache import FeatureCache
from texrel.harness.protocol import PAPER_SETTINGS, PROTOCOL, _index, _protocol
from texrel.harness.results import Plan

__all__ = ["REFERENCE", "run", "variants", "write_report"]

REFERENCE = "all"
_PREFIX = "no_"


def variants(root) -> list[str]:
    """The variants in ``root``: ``all`` first, then the others by name.

    Raises TexrelError when ``root`` has no ``all/objects`` dataset, a
    variant's name does not say what it switches off, or (where the datasets
    say what made them, ``dataset_info.json``) a variant was made with other
    effects off than its name says, or to another design (seeds, counts)
    than ``all``.
    """
    root = Path(root)
    if not root.is_dir():
        raise TexrelError(f"{root}: not a folder")
    names = sorted(p.name for p in root.iterdir() if (p / "objects").is_dir())
    if REFERENCE not in names:
        raise TexrelError(f"{root}: needs {REFERENCE}/objects, the variant with every effect on")
    bad = [n for n in names if n != REFERENCE and not n.startswith(_PREFIX)]
    if bad:
        raise TexrelError(
            f"{root}: variant folders are {REFERENCE} or {_PREFIX}<effect>, got {bad}"
        )
    ordered = [REFERENCE] + [n for n in names if n != REFERENCE]
    _check_made(root, ordered)
    return ordered


def _check_made(root: Path, names: list[str]) -> None:
    """Each variant's datasets were made as its name says (when they say so)."""
    base: dict = {}
    for name in names:
        for part in ("objects", "tables"):
            folder = root / name / part
            info = read_dataset_info(folder) if folder.is_dir() else None
            if info is None:
                continue
            want = [] if name == REFERENCE else [name[len(_PREFIX) :]]
            if list(info.effects_off) != want:
                raise TexrelError(
                    f"{folder}: made with effects {list(info.effects_off)} off, "
                    f"but its folder says {want}"
                )
            if base.setdefault(part, info.design) != info.design:
                raise TexrelError(
                    f"{folder}: made to another design (seeds, counts) than {REFERENCE}"
                )


def _recognition(dataset: BopDataset, cache_folder, plan: Plan, jobs: int, log) -> dict:
    index = _index(dataset, plan.objects)
    configs = {
        "paper": (PAPER_SETTINGS, FOREST_PAPER_DEPTH),
        "default": (Settings(), FOREST_MAX_DEPTH),
    }
    out = {}
    with FeatureCache(cache_folder, dataset, jobs, log) as cache:
        for key, (settings, depth) in configs.items():
            r = _protocol(cache, index, settings, plan, plan.seeds, None, depth)
            out[key] = {
                "mean": r.mean,
                "std": r.std,
                "runs": len(r.runs),
                "n_test": r.test_samples,
                "no_object": r.test_no_object,
            }
    return out


def _pose(objects: BopDataset, tables: BopDataset, out: Path, jobs: int, log) -> dict:
    from texrel.harness.pose_eval import run as pose_run
    from texrel.training import extract_features, train

    settings = Settings()
    feats = extract_features(objects, settings, keep_clouds=True, jobs=jobs)
    model = train(feats["X"], feats["y"], settings, 0, feats["clouds"], feats["poses"])
    metrics = pose_run(tables, model, "training", out, log)
    pose = metrics["pose"]
    return {
        "recognition": metrics["recognition_accuracy"],
        "add_s_recall": metrics["recall_over_all_instances"],
        "ar": metrics["ar"],
        "median_re_deg": pose.get("median_re_sym"),
        "median_te_mm": pose.get("median_te_sym"),
        "objects": pose.get("count"),
    }


def run(root, out, plan: Plan, jobs: int = 1, log=None) -> dict:
    """Run every variant of ``root``; writes and returns ``realism.json``'s content.

    Parameters
    ----------
    root : folder of variants (see the module docstring).
    out : folder for the report, the feature caches and the pose results.
    plan : Plan
        Objects, samples per object and seeds of the recognition protocol.
    jobs : int
        Feature-extraction processes.
    log : callable, optional
    """
    out = Path(out)
    t0 = time.perf_counter()
    rows = {}
    for name in variants(root):
        folder = Path(root) / name
        objects = BopDataset(folder / "objects", "train")
        row = {"recognition": _recognition(objects, out / "cache" / name, plan, jobs, log)}
        if (folder / "tables").is_dir():
            tables = BopDataset(folder / "tables", "test")
            row["pose"] = _pose(objects, tables, out / "pose" / name, jobs, log)
        rows[name] = row
        if log:
            paper = row["recognition"]["paper"]
            log(f"realism {name}: paper configuration {100 * paper['mean']:.1f} %")
    result = {
        "protocol": PROTOCOL,
        "reference": REFERENCE,
        "plan": {
            "objects": plan.objects,
            "train_per_object": plan.train_per_object,
            "test_per_object": plan.test_per_object,
            "seeds": plan.seeds,
        },
        "variants": rows,
        "seconds": time.perf_counter() - t0,
    }
    write_json(out / "realism.json", result)
    write_report(result, out)
    return result


def _label(name: str) -> str:
    return "every effect on" if name == REFERENCE else f"{name[len(_PREFIX) :]} off"


def write_report(result: dict, out: Path) -> Path:
    """``realism.md`` (the table) and ``realism.png`` (recognition and pose per variant)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result["variants"]
    ref = rows[result["reference"]]
    names = list(rows)

    def pct(x):
        return "–" if x is None else f"{100 * x:.1f}"

    def delta(value, base):
        if value is None or base is None:
            return ""
        return f" ({round(100 * (value - base), 1) + 0.0:+.1f})"  # no "-0.0"

    lines = [
        "# What each sensor effect costs",
        "",
        f"Recognition: {result['protocol']}; mean ± std over the held-out presets × "
        f"{result['plan']['seeds']} forest seeds. Paper configuration: the paper's "
        "signature, its calibration (eqs. 1, 2) and a forest of depth 10. Pose: texrel's "
        "default model on the variant's tables (§V), ADD(-S) recall and the BOP average "
        "recall. In brackets: points against every effect on.",
        "",
        "| variant | paper config. % | default % | pose recog. % | ADD(-S) % | AR |",
        "|---|---|---|---|---|---|",
    ]
    for name in names:
        rec, pose = rows[name]["recognition"], rows[name].get("pose", {})
        base = {} if name == result["reference"] else ref
        cells = []
        for key in ("paper", "default"):
            r = rec.get(key)
            cells.append(
                "–"
                if r is None
                else f"{pct(r['mean'])} ± {pct(r['std'])}"
                + delta(r["mean"], base.get("recognition", {}).get(key, {}).get("mean"))
            )
        refpose = base.get("pose", {})
        for key in ("recognition", "add_s_recall"):
            cells.append(pct(pose.get(key)) + delta(pose.get(key), refpose.get(key)))
        ar = pose.get("ar")
        cells.append("–" if ar is None else f"{ar:.3f}")
        lines.append(f"| {_label(name)} | " + " | ".join(cells) + " |")
    (out / "realism.md").write_text("\n".join(lines) + "\n")

    fig, ax = plt.subplots(figsize=(8, 4))
    x = range(len(names))
    paper = [rows[n]["recognition"]["paper"] for n in names]
    ax.bar(
        [i - 0.2 for i in x],
        [100 * p["mean"] for p in paper],
        0.4,
        yerr=[100 * p["std"] for p in paper],
        label="recognition, paper configuration",
    )
    ars = [rows[n].get("pose", {}).get("ar") for n in names]
    if any(a is not None for a in ars):
        ax.bar([i + 0.2 for i in x], [100 * (a or 0) for a in ars], 0.4, label="pose AR × 100")
    ax.set_xticks(list(x), [_label(n) for n in names], rotation=20, ha="right")
    ax.set_ylabel("%")
    ax.set_ylim(0, 100)
    ax.legend(loc="lower right")
    ax.set_title("What each sensor effect costs")
    fig.tight_layout()
    fig.savefig(out / "realism.png", dpi=120)
    plt.close(fig)
    return out / "realism.md"
