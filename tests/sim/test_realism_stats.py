"""The Kinect model against real Kinect captures: every depth statistic of a
small simulated set in the matching scene (scenes/osd_kinect.toml) stays in
its band of the eight Object Segmentation Database scenes kept in
tests/data/osd, so a change to the sensor model that leaves the real
Kinect's behaviour fails the suite."""

from pathlib import Path

import numpy as np
import pytest

from texrel.cli import main
from texrel.sensor_stats import compare, measure

ROOT = Path(__file__).parents[2]
OSD = ROOT / "tests" / "data" / "osd"


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    out = tmp_path_factory.mktemp("osd") / "tables"
    args = ["generate-tables", "--scene", str(ROOT / "scenes" / "osd_kinect.toml")]
    args += ["--objects", str(ROOT / "scenes" / "osd_objects.toml"), "--tables", "4"]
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
