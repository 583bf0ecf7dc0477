"""The Kinect model against real Kinect captures: every depth statistic of a
small simulated set in the matching scene (scenes/osd_kinect.toml) stays in
its band of the eight Object Segmentation Database scenes kept in
tests/data/osd, so a change to the sensor model that leaves the real
Kinect's behaviour fails the suite."""

from pathlib import Path

import numpy as np
import pytest

from texrel.bop import read_json
from texrel.cli import main
from texrel.errors import TexrelError
from texrel.harness.sensor_stats import compare, declared_ir_black, measure

ROOT = Path(__file__).parents[2]
OSD = ROOT / "tests" / "data" / "osd"


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    out = tmp_path_factory.mktemp("osd") / "tables"
    args = ["generate-tables", "--cell", str(ROOT / "scenes" / "osd_kinect.toml")]
    args += ["--object-set", str(ROOT / "scenes" / "osd_objects.toml"), "--tables", "4"]
    args += ["--per-table", "2-4", "--seed", "0", "--out", str(out)]
    assert main(args) == 0
    return out


def test_the_matching_scene_holds_every_statistic_of_the_real_kinect(simulated):
    real, sim = measure(OSD), measure(simulated)
    rows = compare(real, sim)
    judged = [r for r in rows if r["ok"] is not None]
    # the valid shares, and sigma, autocorrelation and step in at least two distance bins
    assert {r["statistic"] for r in judged} >= {
        "object valid, luma 0-40",
        "object valid, luma 140-256",
        "table valid",
    }
    assert sum(r["statistic"].startswith("table σ") for r in judged) >= 2
    outside = [
        f"{r['statistic']}: {r['value']:.3f} vs {r['reference']:.3f}" for r in judged if not r["ok"]
    ]
    assert not outside


def test_the_real_statistics_are_the_published_ones():
    # DESIGN "Sensor facts", measured on the database: object pixels with
    # depth at 0.98 for luma 0-80, the table's residual autocorrelation
    # 0.73, 0.61, 0.42, 0.12 at lags 1, 2, 4, 8 px
    real = measure(OSD)
    assert real.object_valid[0] == pytest.approx(0.98, abs=0.01)
    assert real.table_valid == pytest.approx(0.99, abs=0.01)
    # (on 8 of the 45 scenes: the median over the distance bins of 20 tiles or more)
    acf = [a for a, n in zip(real.acf, real.tiles, strict=True) if n >= 20]
    assert np.median(acf, axis=0) == pytest.approx([0.73, 0.61, 0.42, 0.12], abs=0.04)


def test_objects_declared_ir_black_are_left_out_and_the_rest_kept(simulated):
    # the set's models declare their near-infrared reflectance (the cell's
    # materials: paper 0.70, painted 0.50, plastic 0.60; sim/defaults.py)
    infos = read_json(simulated / "models" / "models_info.json")
    declared = {int(k): e["ir_reflectance"] for k, e in infos.items()}
    assert set(declared.values()) == {0.7, 0.5, 0.6}
    assert declared_ir_black(simulated, 0.55) == {k for k, r in declared.items() if r == 0.5}
    full = measure(simulated, 2)
    assert {**measure(simulated, 2, ir_black=0.45).as_dict()} == full.as_dict()
    most = measure(simulated, 2, ir_black=0.65)
    assert most.left_out == sorted(k for k, r in declared.items() if r < 0.65)
    assert sum(most.object_pixels) < sum(full.object_pixels)
    # the objects left out are still kept off the table
    assert most.table_valid == full.table_valid
    assert most.sigma_mm == full.sigma_mm
    for bad in (0.0, 1.0, -0.2):
        with pytest.raises(TexrelError, match="ir_black: must be between 0 and 1"):
            measure(simulated, 1, ir_black=bad)
