"""Every verb refuses each bad value of each of its arguments at the boundary:
exit status 2, one line naming the argument, nothing written."""

import argparse
from pathlib import Path

import pytest

from texrel.arguments import (
    choice_of,
    choices_of,
    count_range,
    fraction,
    id_ranges,
    non_negative_int,
    positive_int,
)
from texrel.cli import main

ROOT = Path(__file__).parents[1]
SCENE = str(ROOT / "scenes" / "workcell.toml")


def test_integer_types_take_their_range_and_refuse_the_rest():
    assert positive_int("3") == 3 and non_negative_int("0") == 0
    for parse, bad in ((positive_int, ("0", "-3", "2.5", "x")), (non_negative_int, ("-1", "1e3"))):
        for text in bad:
            with pytest.raises(argparse.ArgumentTypeError):
                parse(text)


def test_fractions_lie_strictly_between_0_and_1():
    assert fraction("0.2") == 0.2 and fraction("1e-3") == 0.001
    for text in ("0", "1", "-0.5", "1.5", "nan", "x"):
        with pytest.raises(argparse.ArgumentTypeError):
            fraction(text)


def test_ranges_are_read_as_written():
    assert id_ranges("1-3,7") == (1, 2, 3, 7)
    assert count_range("3-6") == (3, 6) and count_range("4") == (4, 4)
    for text in ("3,9", "6-3", "0-2", "3-", "a-b"):  # "3,9" was once read as 3-9
        with pytest.raises(argparse.ArgumentTypeError):
            count_range(text)
    for text in ("0-3", "5-2", "x"):
        with pytest.raises(argparse.ArgumentTypeError):
            id_ranges(text)


def test_choices_come_from_the_registries():
    from sim.placement.layouts import LAYOUTS
    from texrel.defaults import SEGMENTATIONS

    layout = choice_of("sim.placement.layouts", "LAYOUTS")
    assert [layout(n) for n in LAYOUTS] == list(LAYOUTS)
    with pytest.raises(argparse.ArgumentTypeError, match=r"unknown 'heap'; choose from \["):
        layout("heap")
    methods = choices_of("texrel.defaults", "SEGMENTATIONS")
    assert methods("convex, euclidean") == ("convex", "euclidean")
    for text in ("", ",", "convex,convex", f"{SEGMENTATIONS[0]},nonsense"):
        with pytest.raises(argparse.ArgumentTypeError):
            methods(text)


OUT = "OUT"  # replaced by a folder that must not appear
_DATA = ["--data", "DATA"]
_TABLE = ["--cell", SCENE]
# (the verb's words and the arguments it needs, the bad argument, its bad values)
CASES = [
    ([], "--threads", ["0", "-2", "two"]),
    (["train", *_DATA, "--out", OUT], "--seed", ["-1", "x"]),
    (["train", *_DATA, "--out", OUT], "--jobs", ["0", "-4"]),
    (["train", *_DATA, "--out", OUT], "--samples-per-object", ["-3", "0"]),
    (["train", *_DATA, "--out", OUT], "--features", ["nonsense"]),
    (["train", *_DATA, "--out", OUT], "--object-ids", ["0-3", "5-2"]),
    (["train", *_DATA, "--out", OUT], "--sensor", ["sonar"]),
    (["train", *_DATA, "--out", OUT], "--calibration", ["cubic"]),
    (["evaluate", *_DATA, "--model", "M", "--out", OUT], "--jobs", ["0"]),
    (["recognize", *_DATA, "--model", "M", "--image", "0"], "--scene-id", ["-1"]),
    (["recognize", *_DATA, "--model", "M", "--scene-id", "0"], "--image", ["-1"]),
    (["pose", *_DATA, "--model", "M", "--out", OUT], "--segmentation", ["kmeans"]),
    (["pose", *_DATA, "--model", "M", "--out", OUT], "--model-source", ["cad"]),
    (["segment", *_DATA, "--out", OUT], "--segmentation", ["kmeans"]),
    (["sensor-stats", *_DATA, "--out", OUT], "--limit", ["0", "-1"]),
    (["sensor-stats", *_DATA, "--out", OUT], "--ir-black", ["0", "1", "-0.1", "a"]),
    (["experiment", "paper", *_DATA, "--out", OUT], "--jobs", ["0", "-1"]),
    (["experiment", "validate", *_DATA, "--out", OUT], "--train-per-object", ["-2", "0"]),
    (["experiment", "validate", *_DATA, "--out", OUT], "--test-per-object", ["0"]),
    (["experiment", "rows", *_DATA, "--out", OUT], "--rows", ["colour,nonsense", ",", ""]),
    (["experiment", "realism", *_DATA, "--out", OUT], "--jobs", ["0"]),
    (
        ["experiment", "robustness", *_DATA, "--model", "M", "--out", OUT],
        "--segmentation",
        ["regions,nonsense", ",", "convex,convex"],
    ),
    (
        ["experiment", "open-set", "--dev", "DATA", "--test", "M", "--model", "M", "--out", OUT],
        "--segmentation",
        ["kmeans", ","],
    ),
    (["render", "--object", "1", "--out", OUT], "--seed", ["-1"]),
    (["render", "--object", "1", "--out", OUT], "--backend", ["povray"]),
    (["render", "--out", OUT], "--object", ["0", "-5"]),
    (["generate", *_TABLE, "--out", OUT], "--seed", ["-1"]),
    (["generate", *_TABLE, "--out", OUT], "--samples", ["0", "-3"]),
    (["generate", *_TABLE, "--out", OUT], "--workers", ["0"]),
    (["generate", *_TABLE, "--out", OUT], "--backend", ["povray"]),
    (["generate", *_TABLE, "--out", OUT], "--executor", ["slurm"]),
    (["generate", *_TABLE, "--out", OUT], "--recycle", ["0"]),
    (["generate", *_TABLE, "--out", OUT], "--shard", ["3/3", "1of3", "-1/2"]),
    (["generate", *_TABLE, "--out", OUT], "--off", ["colour"]),
    (["generate", *_TABLE, "--out", OUT], "--object-ids", ["0"]),
    (["generate-tables", *_TABLE, "--tables", "2", "--out", OUT], "--per-table", ["3,9", "5-3"]),
    (["generate-tables", *_TABLE, "--out", OUT], "--tables", ["0", "-1"]),
    (["generate-tables", *_TABLE, "--tables", "2", "--out", OUT], "--distractors", ["-1"]),
    (["generate-tables", *_TABLE, "--tables", "2", "--out", OUT], "--layout", ["heap"]),
    (["colour-check", *_TABLE, "--out", OUT], "--seed", ["-1"]),
    (["colour-check", *_TABLE, "--out", OUT], "--colour-model", ["cmyk"]),
    (["demo", "--out", OUT], "--object-count", ["0"]),
    (["demo", "--out", OUT], "--samples", ["0"]),
    (["demo", "--out", OUT], "--tables", ["0"]),
    (["demo", "--out", OUT], "--workers", ["0"]),
]


@pytest.mark.parametrize(
    "words, name, bad",
    [(w, n, b) for w, n, values in CASES for b in values],
    ids=lambda v: v if isinstance(v, str) else (v[0] if v else "texrel"),
)
def test_every_bad_argument_exits_2_on_one_line_writing_nothing(tmp_path, capsys, words, name, bad):
    out = tmp_path / "out"
    argv = [str(out) if w == OUT else str(tmp_path / w) if w in ("DATA", "M") else w for w in words]
    argv = [name, bad, "check-cell"] if not words else [*argv, name, bad]
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert captured.out == "" and len(lines) == 1, captured.err
    assert lines[0].startswith("texrel") and f"argument {name}" in lines[0], lines[0]
    assert "Traceback" not in captured.err
    assert not out.exists() and not list(tmp_path.iterdir())


def test_the_library_refuses_the_same_values_from_python(tmp_path):
    # the checks behind the CLI's types hold for callers of the library too,
    # before anything is read or written
    from sim.generate.plan import GenerateConfig, check_run
    from texrel.errors import TexrelError
    from texrel.front_end import Settings
    from texrel.training import extract_features, select

    config = GenerateConfig(SCENE, str(ROOT / "scenes" / "objects100.toml"), "objects", -1, ())
    with pytest.raises(TexrelError, match=r"^seed must be an integer >= 0, got -1$"):
        check_run(config)
    with pytest.raises(TexrelError, match=r"^jobs must be an integer >= 1, got 0$"):
        extract_features(None, Settings(), jobs=0)
    with pytest.raises(TexrelError, match=r"^images per object must be an integer >= 1, got -3$"):
        select(None, per_object=-3)
    with pytest.raises(TexrelError, match=r"^seed must be an integer >= 0, got -2$"):
        select(None, seed=-2)
    with pytest.raises(TexrelError, match=r"^objects: an empty subset$"):
        select(None, objects=())
    import numpy as np

    with pytest.raises(TexrelError, match=r"^jobs must be an integer >= 1, got True$"):
        extract_features(None, Settings(), jobs=True)
    with pytest.raises(TexrelError, match=r"^objects: an empty subset$"):
        select(None, per_object=np.int64(3), seed=np.int64(0), objects=())  # numpy ints pass


RENAMED = [  # (words, former spelling, spelling, value): one meaning per flag
    (["check-cell"], "--scene", "--cell", SCENE),
    (["objects", "list"], "--objects", "--object-set", "x.toml"),
    (["generate", "--out", "D"], "--objects-subset", "--object-ids", "1-3"),
    (["train", "--data", "D", "--out", "M"], "--objects", "--object-ids", "1-3"),
    (["recognize", "--data", "D", "--model", "M", "--image", "0"], "--scene", "--scene-id", "2"),
    (["colour-check", "--out", "D"], "--model", "--colour-model", "rgb"),
    (["demo"], "--objects", "--object-count", "5"),
    (["demo"], "--objects-file", "--object-set", "x.toml"),
]


@pytest.mark.parametrize(
    "words, old, new, value", RENAMED, ids=lambda v: v if isinstance(v, str) else ""
)
def test_a_former_spelling_reads_as_the_flag_with_a_warning(capsys, words, old, new, value):
    from texrel.cli import _parser

    parser = _parser()
    now = parser.parse_args([*words, new, value])
    assert capsys.readouterr().err == ""
    before = parser.parse_args([*words, old, value])
    assert vars(before) == vars(now)
    verb = " ".join(w for w in words[:2] if not w.startswith("-"))
    assert capsys.readouterr().err == f"texrel {verb}: warning: {old} is now {new}\n"
