"""How recognition and pose hold up under clutter: ``texrel experiment robustness``.

The tables folder holds one BOP dataset of tables (``texrel generate-tables``)
or one per sub-folder, each a group named after its folder (one per layout,
say ``separated``, ``touching``, ``occluding``, ``pile``). Every table is
segmented by each chosen method (:data:`texrel.defaults.SEGMENTATIONS`),
recognised and posed by one model (:func:`texrel.harness.pose_eval.run`), and each
ground-truth instance is scored. The report gives, per group and method:

- segmentation: instances held whole by one cluster (``correct``), clusters
  holding two or more instances (``merged``), instances cut in two or more
  (``split``), precision and recall;
- recognition of trained objects (over their clusters) and rejection of
  objects the model never saw (distractors): the paper's vote threshold
  alone, and the open-set rule (:attr:`texrel.pose.Detection.known`), with
  the share of trained objects held whole by one cluster that it flags, and
  of those recognised right (the answers the rule throws away);
- pose: ADD(-S) recall and the BOP average recall over every trained
  instance, missed ones counting as failures;

and, pooled over groups, the same per visible fraction (an instance's
smallest ``visib_fract`` over the RGBD sensors) and per capture condition
(the lighting, and every randomised quantity a dataset records: texts by
value, numbers split at their terciles). Shares carry their count and a 95 % Wilson interval over
instances. Writes ``robustness.json``, ``robustness.md`` and
``robustness.png`` next to each run's ``texrel pose`` output.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from texrel.bop import read_json, write_bytes, write_json
from texrel.dataset import BopDataset
from texrel.errors import TexrelError
from texrel.harness.figures import save_figure
from texrel.segmentation import check_segmentation

__all__ = ["VISIBLE_BINS", "groups", "run", "share", "wilson"]

VISIBLE_BINS = (0.0, 0.3, 0.5, 0.7, 0.9, 1.0 + 1e-9)  # visible-fraction bin edges
_Z = 1.959964  # the 97.5 % normal quantile


def wilson(k: int, n: int) -> tuple[float, float]:
    """The 95 % Wilson score interval of k successes in n trials (n > 0)."""
    p = k / n
    centre = (p + _Z**2 / (2 * n)) / (1 + _Z**2 / n)
    half = _Z * np.sqrt(p * (1 - p) / n + _Z**2 / (4 * n * n)) / (1 + _Z**2 / n)
    # within [0, 1]: at k = 0 or n the bound is exact, rounding aside
    return max(0.0, float(centre - half)), min(1.0, float(centre + half))


def share(flags) -> dict:
    """``k`` of ``n`` true flags, their share and its 95 % Wilson interval."""
    flags = [bool(f) for f in flags]
    k, n = sum(flags), len(flags)
    if not n:
        return {"k": 0, "n": 0, "share": None, "low": None, "high": None}
    low, high = wilson(k, n)
    return {"k": k, "n": n, "share": k / n, "low": low, "high": high}


def groups(root) -> dict[str, Path]:
    """The table datasets of ``root`` by group name: ``root`` itself when it
    is a dataset (named after it), else each sub-folder that is one."""
    root = Path(root)
    if not root.is_dir():
        raise TexrelError(f"{root}: not a folder")
    if (root / "test").is_dir():
        return {root.name: root}
    found = {p.name: p for p in sorted(root.iterdir()) if (p / "test").is_dir()}
    if not found:
        raise TexrelError(f"{root}: no dataset of tables (a folder with test/) in it or under it")
    return found


def _figures(metrics: dict, instances: list[dict]) -> dict:
    """One run's segmentation, recognition, rejection and pose figures."""
    trained = [i for i in instances if i["trained"]]
    distractors = [i for i in instances if not i["trained"] and i["clustered"]]
    known_clusters = [i for i in trained if i["clustered"]]
    whole = [i for i in known_clusters if i["segmented"]]
    return {
        "segmentation": metrics["segmentation"],
        "recognition": share(i["recognised"] for i in known_clusters),
        "rejected_threshold": metrics["unknown_rejection_rate"],
        "distractors_flagged": share(not i["known"] for i in distractors),
        "known_flagged": share(not i["known"] for i in whole),
        "right_flagged": share(not i["known"] for i in whole if i["recognised"]),
        "pose_recall": share(i["pose_correct"] for i in trained),
        "ar": metrics["ar"],
        "instances": len(instances),
        "distractor_instances": sum(not i["trained"] for i in instances),
    }


def _by(instances: list[dict], key, labels) -> dict:
    """Recognition and pose figures of the trained instances per ``key(i)`` value."""
    out = {}
    for label in labels:
        mine = [i for i in instances if i["trained"] and key(i) == label]
        if mine:
            out[label] = {
                "segmented": share(i["segmented"] for i in mine),
                "recognised": share(i["recognised"] for i in mine),
                "pose_recall": share(i["pose_correct"] for i in mine),
                "ar": float(np.mean([i["ar"] for i in mine])),
            }
    return out


def _visible_bin(fraction) -> str:
    if fraction is None:
        return "unknown"
    k = int(np.searchsorted(VISIBLE_BINS, fraction, side="right")) - 1
    return f"{VISIBLE_BINS[k]:.1f}-{min(VISIBLE_BINS[k + 1], 1.0):.1f}"


def _conditions(instances: list[dict]) -> dict[str, callable]:
    """Per condition, the function giving an instance's label: the lighting,
    each recorded text condition by value, and each numeric one split at its
    terciles (``low``, ``middle``, ``high``); conditions that never vary are
    left out."""
    out = {"lighting": lambda i: i["lighting"]}
    for name in sorted({k for i in instances for k in i.get("conditions", {})}):
        values = [i["conditions"][name] for i in instances if name in i.get("conditions", {})]
        if len(set(values)) < 2:
            continue
        if all(isinstance(v, str) for v in values):
            out[name] = lambda i, name=name: i.get("conditions", {}).get(name, "unknown")
            continue
        lo, hi = np.percentile(np.asarray(values, float), [100 / 3, 200 / 3])

        def label(i, name=name, lo=lo, hi=hi):
            v = i.get("conditions", {}).get(name)
            if v is None:
                return "unknown"
            return "low" if v < lo else ("high" if v > hi else "middle")

        out[name] = label
    return out


def run(tables, model, out, methods=("euclidean", "regions"), log=None) -> dict:
    """Pose every table of every group with each segmentation method and
    write the robustness report (see the module docstring).

    Parameters
    ----------
    tables : path
        A dataset of tables, or a folder of them (one group each).
    model : texrel.recognize.Model
        Trained with pose references.
    out : path
        Report folder; each run's ``texrel pose`` output goes to
        ``OUT/<group>/<method>/``.
    methods : sequence of str
        Segmentation methods, at least one.
    log : callable, optional

    Returns
    -------
    The results written to ``robustness.json``.
    """
    methods = tuple(methods)
    if not methods:
        raise TexrelError("robustness needs at least one segmentation method")
    for m in methods:
        check_segmentation(m)
    from texrel.harness.pose_eval import run as pose_run

    out = Path(out)
    found = groups(tables)
    t0 = time.perf_counter()
    results = {"groups": {}, "visible": {}, "conditions": {}, "methods": list(methods)}
    pooled = {m: [] for m in methods}
    for name, folder in found.items():
        dataset = BopDataset(folder, "test")
        for m in methods:
            folder_out = out / name / m
            metrics = pose_run(dataset, model, "training", folder_out, log, segmentation=m)
            instances = read_json(folder_out / "instances.json")
            for i in instances:
                i["group"] = name
            pooled[m] += instances
            results["groups"].setdefault(name, {})[m] = _figures(metrics, instances)
    for m in methods:
        bins = sorted({_visible_bin(i["visib_fract"]) for i in pooled[m]})
        results["visible"][m] = _by(pooled[m], lambda i: _visible_bin(i["visib_fract"]), bins)
        results["conditions"][m] = {
            name: _by(pooled[m], key, sorted({key(i) for i in pooled[m]}))
            for name, key in _conditions(pooled[m]).items()
        }
    results["seconds"] = time.perf_counter() - t0
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "robustness.json", results)
    _plot(out / "robustness.png", results)
    write_bytes(out / "robustness.md", _markdown(results, tables).encode())
    return results


def _pct(s: dict) -> str:
    if s["n"] == 0:
        return "–"
    interval = f"{100 * s['low']:.0f}–{100 * s['high']:.0f}"
    return f"{100 * s['share']:.1f} % ({s['k']}/{s['n']}; {interval})"


def _number(value) -> str:
    return "–" if value is None else f"{value:.3f}"


def _markdown(results: dict, tables) -> str:
    methods = results["methods"]
    lines = [
        "# Robustness under clutter",
        "",
        f"Tables: `{tables}`; segmentation methods: {', '.join(methods)} "
        f"({results['seconds'] / 60:.1f} min). Shares give k/n and a 95 % Wilson "
        "interval over instances. Recognition is over trained objects' clusters; "
        "distractors are objects the model never saw, each cluster matched to "
        "one counts; pose recall (ADD(-S) within 0.1 d) and AR (BOP 2019+) are "
        "over every trained instance, missed ones as failures. The paper "
        "separates objects (§V) and has no open-set rule: the threshold column "
        "is its 0.25 vote share alone.",
        "",
        "| group | segmentation | correct | merged | split | recognition "
        "| distractors rejected (threshold) | distractors rejected (open-set rule) "
        "| trained, segmented, flagged | of them recognised right, flagged | pose recall | AR |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, by_method in results["groups"].items():
        for m in methods:
            f = by_method[m]
            seg = f["segmentation"]
            threshold = f["rejected_threshold"]
            lines.append(
                f"| {name} | {m} | {seg['correct']}/{seg['instances']} | {seg['merged']} "
                f"| {seg['split']} | {_pct(f['recognition'])} "
                f"| {'–' if threshold is None else f'{100 * threshold:.1f} %'} "
                f"| {_pct(f['distractors_flagged'])} | {_pct(f['known_flagged'])} "
                f"| {_pct(f['right_flagged'])} "
                f"| {_pct(f['pose_recall'])} | {_number(f['ar'])} |"
            )
    lines += ["", "## Per visible fraction (trained instances, all groups)", ""]
    lines += _by_table(results["visible"], methods)
    for m in methods:
        for name, table in results["conditions"][m].items():
            lines += ["", f"## Per {name} ({m} segmentation, trained instances)", ""]
            lines += _by_table({m: table}, [m])
    return "\n".join(lines) + "\n"


def _by_table(table: dict, methods) -> list[str]:
    lines = [
        "| value | segmentation | segmented | recognised | pose recall | AR |",
        "|---|---|---|---|---|---|",
    ]
    for m in methods:
        for label, f in table[m].items():
            lines.append(
                f"| {label} | {m} | {_pct(f['segmented'])} | {_pct(f['recognised'])} "
                f"| {_pct(f['pose_recall'])} | {f['ar']:.3f} |"
            )
    return lines


def _plot(path: Path, results: dict) -> None:
    """Correctly segmented share per group and pose recall per visible fraction."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = results["methods"]
    names = list(results["groups"])
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4))
    width = 0.8 / len(methods)
    for k, m in enumerate(methods):
        seg = [results["groups"][g][m]["segmentation"] for g in names]
        left.bar(
            np.arange(len(names)) + k * width,
            [s["correct"] / s["instances"] if s["instances"] else 0 for s in seg],
            width,
            label=m,
        )
        bins = list(results["visible"][m])
        right.plot(bins, [results["visible"][m][b]["pose_recall"]["share"] for b in bins], "o-")
        right.plot(
            bins, [results["visible"][m][b]["recognised"]["share"] for b in bins], "s--", label=m
        )
    left.set_xticks(np.arange(len(names)) + width * (len(methods) - 1) / 2, names)
    left.set_ylabel("instances segmented correctly")
    left.set_ylim(0, 1)
    left.legend()
    right.set_xlabel("visible fraction (smallest over the RGBD sensors)")
    right.set_ylabel("recognised (dashed), pose recall (solid)")
    right.set_ylim(0, 1)
    right.legend()
    fig.tight_layout()
    save_figure(fig, path)
