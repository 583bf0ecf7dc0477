import subprocess
import sys

import pytest

from texrel.dataset_info import DatasetInfo, write_dataset_info
from texrel.errors import TexrelError
from texrel.harness.realism import variants, write_report


def _variant(root, name, tables=False):
    (root / name / "objects").mkdir(parents=True)
    if tables:
        (root / name / "tables").mkdir()


def test_variants_put_every_effect_on_first_and_name_what_is_off(tmp_path):
    for name in ("no_lens", "all", "no_calibration_error"):
        _variant(tmp_path, name)
    (tmp_path / "notes").mkdir()  # no objects/: not a variant
    assert variants(tmp_path) == ["all", "no_calibration_error", "no_lens"]


@pytest.mark.parametrize(
    "names, words",
    [
        (("no_lens",), "needs all/objects"),
        (("all", "blurry"), "variant folders are all or no_<effect>, got ['blurry']"),
    ],
)
def test_a_realism_folder_without_its_reference_is_refused(tmp_path, names, words):
    for name in names:
        _variant(tmp_path, name)
    with pytest.raises(TexrelError, match=words.replace("[", r"\[").replace("]", r"\]")):
        variants(tmp_path)
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "texrel.cli",
            "experiment",
            "realism",
            "--data",
            str(tmp_path),
            "--out",
            str(tmp_path / "out"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and not (tmp_path / "out").exists()


def test_the_report_compares_each_variant_with_every_effect_on(tmp_path):
    def rec(mean):
        return {"mean": mean, "std": 0.01, "runs": 15, "n_test": 30, "no_object": 0}

    result = {
        "protocol": "§IV-B",
        "reference": "all",
        "plan": {"objects": None, "train_per_object": 20, "test_per_object": 10, "seeds": 5},
        "variants": {
            "all": {
                "recognition": {"paper": rec(0.70), "default": rec(0.80)},
                "pose": {"recognition": 0.9, "add_s_recall": 0.50, "ar": 0.61},
            },
            "no_lens": {
                "recognition": {"paper": rec(0.75), "default": rec(0.78)},
                "pose": {"recognition": 0.9, "add_s_recall": 0.55, "ar": 0.64},
            },
        },
    }
    report = write_report(result, tmp_path).read_text()
    rows = [line for line in report.splitlines() if line.startswith("| ")]
    assert rows[1].startswith("| every effect on | 70.0 ± 1.0 |")
    assert rows[2].startswith("| lens off | 75.0 ± 1.0 (+5.0) | 78.0 ± 1.0 (-2.0) | 90.0 (+0.0) |")
    assert "55.0 (+5.0) | 0.640 |" in rows[2]
    assert (tmp_path / "realism.png").stat().st_size > 0


def test_a_variant_made_otherwise_than_its_name_says_is_refused(tmp_path):
    def made(name, off, seed=0):
        _variant(tmp_path, name)
        design = {"seed": seed, "samples": 6, "subset": [1, 2]}
        info = DatasetInfo({"tool": "test"}, seed, tuple(off), design)
        write_dataset_info(tmp_path / name / "objects", info)

    made("all", [])
    made("no_lens", ["lens"])
    assert variants(tmp_path) == ["all", "no_lens"]
    made("no_bayer", ["lens"])
    with pytest.raises(TexrelError, match=r"no_bayer/objects: made with effects \['lens'\] off"):
        variants(tmp_path)
    (tmp_path / "no_bayer" / "objects" / "dataset_info.json").unlink()
    made("no_ir_dropout", ["ir_dropout"], seed=1)
    with pytest.raises(TexrelError, match=r"made to another design \(seeds, counts\) than all"):
        variants(tmp_path)
