"""The open-set rule's values, chosen on dev tables and reported on test
tables: ``texrel experiment open-set``.

Both table sets are posed as ``texrel experiment robustness`` poses them
(:func:`texrel.harness.robustness.run`, every group and segmentation method, into
``OUT/dev`` and ``OUT/test``). Pooled over groups and methods, every
ground-truth instance's cluster carries what the rule weighs (vote share,
novelty, height error, ``instances.json``). On the dev tables each rule of
:data:`~texrel.defaults.OPEN_SET_GRID` is scored by the share of distractor
clusters it flags, of trained objects held whole by one cluster and of
those recognised right; the rule chosen flags the most distractors while
flagging at most :data:`~texrel.defaults.OPEN_SET_RIGHT_FLAGGED` of the
right answers (ties: fewer trained objects flagged, then the larger values).
The chosen rule and the library's current one (:data:`texrel.pose.OPEN_SET_RULE`)
are then reported on the test tables, which chose nothing. Writes
``open_set.json`` and ``open_set.md``.
"""

from __future__ import annotations

import itertools
from pathlib import Path

from texrel.bop import read_json, write_bytes, write_json
from texrel.defaults import CLUTTER_SEGMENTATIONS, OPEN_SET_GRID, OPEN_SET_RIGHT_FLAGGED
from texrel.errors import TexrelError
from texrel.harness.robustness import run as robustness_run
from texrel.harness.robustness import share
from texrel.pose import OPEN_SET_RULE, passes_open_set

__all__ = ["choose", "rates", "run"]


def _flagged(instance: dict, rule) -> bool:
    return not passes_open_set(
        instance["confidence"], instance["novelty"], instance["height_error"], rule
    )


def rates(instances: list[dict], rule) -> dict:
    """What ``rule`` flags among pooled instances (``instances.json`` rows).

    Returns
    -------
    dict of ``distractors`` (clusters of objects the model never saw),
    ``trained`` (trained objects held whole by one cluster) and ``right``
    (of them recognised right), each a :func:`texrel.harness.robustness.share` of
    the flagged ones.
    """
    distractors = [i for i in instances if not i["trained"] and i["clustered"]]
    whole = [i for i in instances if i["trained"] and i["clustered"] and i["segmented"]]
    return {
        "distractors": share(_flagged(i, rule) for i in distractors),
        "trained": share(_flagged(i, rule) for i in whole),
        "right": share(_flagged(i, rule) for i in whole if i["recognised"]),
    }


def choose(instances: list[dict], grid=OPEN_SET_GRID, most_right=OPEN_SET_RIGHT_FLAGGED):
    """The rule of ``grid`` flagging the most distractors among ``instances``
    while flagging at most ``most_right`` of the right answers; ties go to
    fewer trained objects flagged, then to the larger values.

    Returns
    -------
    (rule, rates of every rule of the grid: list of (rule, :func:`rates`))
    """
    scored = [(rule, rates(instances, rule)) for rule in itertools.product(*grid)]
    allowed = [
        (rule, r) for rule, r in scored if r["right"]["n"] and r["right"]["share"] <= most_right
    ]
    if not allowed:
        raise TexrelError(
            f"no rule of the grid flags at most {100 * most_right:g} % of the right answers"
        )

    def key(item):
        rule, r = item
        larger = tuple(float("inf") if v is None else v for v in rule)
        return (r["distractors"]["share"] or 0.0, -(r["trained"]["share"] or 0.0), larger)

    return max(allowed, key=key)[0], scored


def _pooled(folder: Path) -> list[dict]:
    return [i for path in sorted(folder.glob("*/*/instances.json")) for i in read_json(path)]


def run(dev, test, model, out, methods=CLUTTER_SEGMENTATIONS, log=None) -> dict:
    """Pose both table sets, choose the rule on ``dev``, report it on ``test``.

    Parameters
    ----------
    dev, test : path
        Datasets of tables, or folders of them (one group each), of seeds
        apart.
    model : texrel.recognize.Model
    out : path
        Report folder.
    methods : sequence of str
        Segmentation methods.
    log : callable, optional

    Returns
    -------
    The results written to ``open_set.json``.
    """
    out = Path(out)
    if Path(dev).resolve() == Path(test).resolve():
        raise TexrelError(f"{test}: the test tables are the dev tables; use tables of another seed")
    for split, tables in (("dev", dev), ("test", test)):
        robustness_run(tables, model, out / split, methods, log)
    dev_instances, tested = _pooled(out / "dev"), _pooled(out / "test")
    chosen, scored = choose(dev_instances)
    results = {
        "dev": str(dev),
        "test": str(test),
        "methods": list(methods),
        "criterion": {"most_right_flagged": OPEN_SET_RIGHT_FLAGGED},
        "chosen": list(chosen),
        "current": list(OPEN_SET_RULE),
        "dev_grid": [{"rule": list(rule), **r} for rule, r in scored],
        "dev_chosen": rates(dev_instances, chosen),
        "test_chosen": rates(tested, chosen),
        "test_current": rates(tested, OPEN_SET_RULE),
    }
    write_json(out / "open_set.json", results)
    write_bytes(out / "open_set.md", _markdown(results).encode())
    return results


def _rule(rule) -> str:
    c, d, h = rule
    height = "no height check" if h is None else f"top within {1000 * h:g} mm"
    return f"vote share ≥ {c:g}, novelty ≤ {d:g}, {height}"


def _pct(s: dict) -> str:
    if not s["n"]:
        return "–"
    return (
        f"{100 * s['share']:.1f} % ({s['k']}/{s['n']}; {100 * s['low']:.0f}–{100 * s['high']:.0f})"
    )


def _markdown(results: dict) -> str:
    most = 100 * results["criterion"]["most_right_flagged"]
    rows = [
        ("dev", "chosen", results["chosen"], results["dev_chosen"]),
        ("test", "chosen", results["chosen"], results["test_chosen"]),
        ("test", "current (texrel.defaults)", results["current"], results["test_current"]),
    ]
    lines = [
        "# The open-set rule, chosen on dev tables",
        "",
        f"Dev tables `{results['dev']}`, test tables `{results['test']}`, segmentation "
        f"{', '.join(results['methods'])}, pooled. Criterion: the most distractors flagged "
        f"with at most {most:g} % of the right answers flagged, over "
        f"{len(results['dev_grid'])} rules. Shares: k/n and a 95 % Wilson interval.",
        "",
        "| tables | rule | values | distractors flagged | trained, segmented, flagged "
        "| of them recognised right, flagged |",
        "|---|---|---|---|---|---|",
    ]
    for tables, name, rule, r in rows:
        lines.append(
            f"| {tables} | {name} | {_rule(rule)} | {_pct(r['distractors'])} "
            f"| {_pct(r['trained'])} | {_pct(r['right'])} |"
        )
    return "\n".join(lines) + "\n"
