import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from sim.generate.plan import GenerateConfig
from sim.generate.run import generate
from texrel import defaults
from texrel.dataset import BopDataset
from texrel.defaults import FOREST_MAX_DEPTH, FOREST_MIN_SPLIT, FOREST_PAPER_DEPTH
from texrel.errors import TexrelError
from texrel.features import FeatureSpec, HistogramSpec
from texrel.front_end import Settings, describe, table_objects
from texrel.harness import features_cache
from texrel.harness.curves import view_subsets
from texrel.harness.experiment import run, run_rows
from texrel.harness.features_cache import FeatureCache, feature_defaults
from texrel.harness.figures import FIGURES
from texrel.harness.protocol import (
    _index,
    has_stereo,
    learning_split,
    not_measured,
    protocol_splits,
)
from texrel.harness.report import _row, _rows_table, _validation, write_report, write_rows
from texrel.harness.results import Plan, Validation
from texrel.harness.studies import COLOUR_ARRANGEMENTS, HSV, LAB, SHAPE
from texrel.harness.validation import DEFAULTS, check_disjoint, validate
from texrel.histograms import rebin
from texrel.relations import relation_histograms

ROOT = Path(__file__).parents[2]


def _objects_set(folder, lighting, samples, subset, sensors=None) -> BopDataset:
    """A single-object set of the default cell and object set (seed 5)."""
    config = GenerateConfig(
        str(ROOT / "scenes" / "workcell.toml"),
        str(ROOT / "scenes" / "objects100.toml"),
        "objects",
        5,
        lighting,
        samples=samples,
        subset=subset,
        sensors=sensors,
    )
    generate(config, folder, log=lambda _: None)
    return BopDataset(folder, "train")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """Three objects, six samples each (two per lighting preset)."""
    folder = tmp_path_factory.mktemp("paper") / "d"
    return _objects_set(folder, ("standard", "dark", "bright"), 6, (1, 4, 52))


@pytest.fixture(scope="module")
def kinects_only(tmp_path_factory):
    """One object, one sample per preset, made with the cell's Kinects only."""
    folder = tmp_path_factory.mktemp("kinects") / "d"
    return _objects_set(folder, ("standard", "dark"), 2, (4,), ("kinect1", "kinect2", "kinect3"))


def fake_index():
    """(scene, image, obj, lighting): 4 objects x 3 presets x 10 images."""
    return [
        (obj, 10 * p + k, obj, preset)
        for obj in (1, 2, 3, 4)
        for p, preset in enumerate(("standard", "dark", "bright"))
        for k in range(10)
    ]


def test_protocol_holds_out_each_preset_with_the_asked_counts():
    index = fake_index()
    splits = protocol_splits(index, 20, 10)
    assert [held for held, _, _ in splits] == ["bright", "dark", "standard"]
    for held, train, test in splits:
        assert not set(train) & set(test)
        assert all(index[k][3] != held for k in train)
        assert all(index[k][3] == held for k in test)
        for obj in (1, 2, 3, 4):
            assert sum(index[k][2] == obj for k in train) == 20
            assert sum(index[k][2] == obj for k in test) == 10
    fewer = protocol_splits(index, 5, 3)
    for _, train, test in fewer:
        assert len(train) == 4 * 5 and len(test) == 4 * 3


def test_learning_split_is_nested_and_disjoint_from_test():
    index = fake_index()
    test, train = learning_split(index, (1, 5, 20), 10)
    assert len(test) == 40
    for n in (1, 5, 20):
        assert not set(train[n]) & set(test)
        for obj in (1, 2, 3, 4):
            assert sum(index[k][2] == obj for k in train[n]) == n
    assert set(train[1]) <= set(train[5]) <= set(train[20])
    assert len({index[k][3] for k in train[20]}) == 3  # drawn across all presets


def test_rebinning_equals_counting_at_the_coarser_bins():
    rng = np.random.default_rng(0)
    pts = rng.normal(scale=0.05, size=(300, 3))
    normals = rng.normal(size=(300, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    rgb = rng.random((300, 3))
    for rel, fine, coarse in (
        (("L",), 20, 5),
        (("angle", "distance"), 24, 6),
        (("L", "a", "b"), 10, 5),
    ):
        (f,) = relation_histograms(pts, normals, rgb, [(rel, fine)])
        (c,) = relation_histograms(pts, normals, rgb, [(rel, coarse)])
        assert np.array_equal(rebin(f, coarse), c), rel
        stack = rebin(np.stack([f, 3 * f]), coarse, batch=True)
        assert np.array_equal(stack, [c, 3 * c]), rel


@pytest.mark.parametrize("views", [("kinect1",), ("kinect1", "kinect2"), ()])
def test_cached_signatures_equal_the_live_front_end(dataset, tmp_path, views):
    ids = [(s, i) for s in dataset.scene_ids() for i in dataset.image_ids(s)][::4]
    settings = Settings(views=views)
    X = FeatureCache(tmp_path / "c", dataset, jobs=1).signatures(ids, settings)
    live = np.array([describe(dataset.read(s, i).capture, settings) for s, i in ids])
    assert np.array_equal(X, live)


@pytest.mark.parametrize(
    "views", [("kinect1",), ("kinect2",), ("kinect3",), ("kinect1", "kinect2")]
)
def test_fewer_views_keep_the_cells_workspace_and_find_the_object(dataset, views):
    # one Kinect alone sees more of the cell than the three share (the
    # frame's tubes, a robot arm): the workspace stays that of every Kinect,
    # whether the other views were read or not, so the object is found
    # wherever the chosen views have its depth (a red block loses most of it
    # in some views: IR dropout)
    settings = Settings(views=views)
    checked = 0
    for s in dataset.scene_ids():
        im = dataset.image_ids(s)[0]
        whole = dataset.read(s, im)
        some = dataset.read(s, im, settings.kinds, True, settings.view_names())
        assert sorted(v.name for v in some.capture.views) == sorted(views)
        every = [v.camera for v in whole.capture.rgbd_views]
        assert [c.name for c in some.capture.workspace] == [c.name for c in every]
        for a, b in zip(some.capture.workspace, every, strict=True):
            assert np.allclose(a.K, b.K) and np.allclose(a.world_from_camera, b.world_from_camera)
        depth = [
            np.isfinite(whole.capture.view(n).depth[whole.truth.masks[n] == 1]).mean()
            for n in views
        ]
        if min(depth) < 0.5:
            continue
        checked += 1
        for sample in (whole, some):
            found = table_objects(sample.capture, settings, limit=1)[0]
            for name in views:
                mask = found.cluster.masks[name]
                on_object = (sample.truth.masks[name][mask] == 1).mean()
                assert on_object > 0.5, (s, name, on_object)
    assert checked >= 2


def test_texlets_of_several_view_choices_in_one_read_equal_one_choice_at_a_time(dataset, tmp_path):
    ids = [(s, i) for s in dataset.scene_ids() for i in dataset.image_ids(s)][::5]
    choices = [(), ("kinect1",), ("kinect1", "kinect2")]
    shared = FeatureCache(tmp_path / "shared", dataset, jobs=1)
    together = shared.texlets_of_choices(ids, "kinect", choices)
    assert shared.computed == len(ids) * len(choices)
    alone = FeatureCache(tmp_path / "alone", dataset, jobs=1)
    for views in choices:
        for a, b in zip(together[views], alone.texlets(ids, "kinect", views), strict=True):
            with np.load(a) as x, np.load(b) as y:
                assert sorted(x.files) == sorted(y.files)
                assert all(np.array_equal(x[k], y[k]) for k in x.files), (views, a.name)
    # made once: asking again computes nothing
    shared.texlets_of_choices(ids, "kinect", choices)
    assert shared.computed == len(ids) * len(choices)


def test_a_one_view_ablation_never_reads_the_other_views_files(dataset, tmp_path):
    import shutil

    copy = tmp_path / "d"
    shutil.copytree(dataset.root, copy)
    for other in ("kinect2", "kinect3"):
        for channel in ("rgb", "depth"):
            for png in copy.glob(f"train/*/{channel}_{other}/*.png"):
                png.unlink()
    data = BopDataset(copy, "train")
    ids = [(s, i) for s in data.scene_ids() for i in data.image_ids(s)][::6]
    one = Settings(views=("kinect1",))
    X = FeatureCache(tmp_path / "c", data, jobs=1).signatures(ids, one)
    live = np.array([describe(dataset.read(s, i).capture, one) for s, i in ids])
    assert np.array_equal(X, live)
    with pytest.raises(TexrelError, match=r"rgb_kinect2/000000\.png: missing"):
        FeatureCache(tmp_path / "all", data, jobs=1).signatures(ids[:1], Settings())


def test_cached_features_are_reused_and_recomputed_when_a_setting_changes(
    dataset, tmp_path, monkeypatch
):
    ids = [(s, i) for s in dataset.scene_ids() for i in dataset.image_ids(s)][:4]
    cache = FeatureCache(tmp_path / "c", dataset, jobs=1)
    settings = Settings()
    X = cache.signatures(ids, settings)
    assert cache.computed == 2 * len(ids)  # texlets, then relations
    with FeatureCache(tmp_path / "pooled", dataset, jobs=2) as pooled:  # one pool, two passes
        assert np.array_equal(pooled.signatures(ids, settings), X)
    assert pooled.computed == 2 * len(ids) and pooled._pool is None
    again = FeatureCache(tmp_path / "c", dataset, jobs=1)
    assert np.array_equal(again.signatures(ids, settings), X) and again.computed == 0
    # σ comes from the counts: a new σ computes nothing
    smoother = FeatureSpec(
        "s", tuple(HistogramSpec(h.relations, h.bins, 2.0) for h in settings.spec.histograms)
    )
    again.signatures(ids, Settings(spec=smoother))
    assert again.computed == 0
    # new bins are new counts; new views are new texlets and counts
    coarse = FeatureSpec("c", (HistogramSpec(("angle", "distance"), 6, 0.5),))
    again.signatures(ids, Settings(spec=coarse))
    assert again.computed == len(ids)
    again.signatures(ids, Settings(views=("kinect1",)))
    assert again.computed == 3 * len(ids)
    again.signatures(ids, Settings(calibrate=False))
    assert again.computed == 4 * len(ids)  # colour histograms only; texlets are kept
    again.signatures(ids, Settings(calibration="paper"))
    assert again.computed == 5 * len(ids)
    # a different dataset (identity) never reuses them
    other = FeatureCache(tmp_path / "c", dataset, jobs=1)
    other.dataset_key = "another"
    other.signatures(ids[:1], settings)
    assert other.computed == 2
    # nor does another value of any default a signature depends on, or other feature code
    assert {"TEXLET_STRIDE", "CLUSTER_EPS", "SGBM_BLOCK_SIZE", "RELATION_RANGES"} <= set(
        feature_defaults()
    )
    folder = cache._texlet_folder("kinect", ())
    for name, value in feature_defaults().items():
        with monkeypatch.context() as m:
            m.setattr(defaults, name, [value, "changed"])
            assert cache._texlet_folder("kinect", ()) != folder, name
    with monkeypatch.context() as m:
        m.setattr(features_cache, "code_version", lambda: "other code")
        fresh = FeatureCache(tmp_path / "c", dataset, jobs=1)
        fresh.signatures(ids[:1], settings)
        assert fresh.computed == 2


def test_quick_experiment_writes_every_file_and_a_warm_rerun_computes_nothing(dataset, tmp_path):
    results = run(dataset, tmp_path / "cache", Plan.quick(), jobs=2)
    assert results.objects == 3 and results.samples == 18
    assert results.features_computed > 0
    report = write_report(results, dataset, tmp_path / "report")
    for name in (*FIGURES, "report.md", "results.json"):
        assert (tmp_path / "report" / name).stat().st_size > 0, name
    text = report.read_text()
    assert "| paper configuration | — (the paper's configuration) |" in text
    departs = f"signature texrel; forest depth {FOREST_MAX_DEPTH}; calibration linear"
    assert f"| combined (default) | {departs} |" in text
    assert "Kinect over stereo" in text
    assert results.protocol.forest_depth == FOREST_PAPER_DEPTH != FOREST_MAX_DEPTH  # the headline
    paper, default = results.rows[0], results.rows[1]
    assert (paper.signature, paper.forest_depth, paper.min_samples_split, paper.calibration) == (
        "paper",
        FOREST_PAPER_DEPTH,
        FOREST_MIN_SPLIT,
        "paper",
    )
    assert paper.departures == [] and default.departures
    assert paper.runs == 3 * Plan.quick().seeds and paper.n_test == 3 * 3 * 2  # distinct
    shape = results.row("shape")
    assert shape.departures == ["signature shape", f"forest depth {FOREST_MAX_DEPTH}"]  # no colour
    stored = json.loads((tmp_path / "report" / "results.json").read_text())
    assert stored == json.loads(json.dumps(results.to_json()))
    stored_row = next(r for r in stored["rows"] if r["key"] == "combined_paper")
    assert stored_row["mean"] == results.row("combined_paper").mean
    assert len(stored["protocol"]["runs"]) == 3 * Plan.quick().seeds
    assert set(stored["learning_curves"]) == {"1", "2", "3"}  # the cell's three Kinects
    point = results.learning_curves["3"]["4"]
    assert len(point.runs) == 2 and point.mean == pytest.approx(np.mean(point.runs))
    assert point.std == pytest.approx(np.std(point.runs))
    assert results.top_k == pytest.approx(np.mean(point.top_k))  # §IV-D settings
    three_one = results.views_over["3-1"]
    one = results.learning_curves["1"]["4"]
    assert set(results.views_over) == {"3-1", "3-2"} and three_one.runs == 2
    diffs = 100 * (np.array(point.runs) - np.array(one.runs))
    assert three_one.mean == pytest.approx(diffs.mean()) and three_one.better == (diffs > 0).sum()
    # the §IV-C studies, as the paper ran them, each point labelled with the bins it ran
    plan, sweeps = Plan.quick(), results.sweeps
    figures = {r.figure for r in sweeps}
    assert figures == {"fig09", "fig10", "fig11", "fig12"} | {
        "colour_sigma",
        "shape_sigma",
        "shape_dimensionality",
    }
    for r in (r for r in sweeps if r.figure == "fig09"):
        assert r.bins[0] in plan.colour_bins[len(LAB[r.set]) - 1] and r.sigma == 1.0
    assert {r.set for r in sweeps if r.figure == "fig09"} == set(LAB)
    fig10 = [(r.set, r.calibrate) for r in sweeps if r.figure == "fig10"]
    assert sorted(fig10) == sorted((s, c) for s in (*LAB, *HSV) for c in (True, False))
    assert {r.set for r in sweeps if r.figure == "fig11"} == set(COLOUR_ARRANGEMENTS)
    assert {r.set for r in sweeps if r.figure == "fig12"} == set(SHAPE)
    best = results.best
    fig11 = [r for r in sweeps if r.figure == "fig11" and r.calibrate]
    assert best.colour.mean == max(r.mean for r in fig11)
    assert best.bins["colour 3D"] == plan.colour_bins[2][0]  # the only 3D choice
    chosen = next(r for r in sweeps if r.figure == "fig10" and r.set == "a-b")
    assert chosen.bins == [best.bins["colour 2D"]] and chosen.sigma == best.colour_sigma
    row = results.row("best_combined")
    assert row.departures == ["signature best of the studies"]
    assert (row.forest_depth, row.calibration) == (FOREST_PAPER_DEPTH, "paper")
    assert "the row 'best of the §IV-C studies' is therefore a best-of figure" in text
    # ceilings of the cues each row sees (objects 1, 4 and 52 differ in both)
    assert {r.ceiling for r in results.rows} == {1.0}
    assert "No validation was given" in text
    warm = run(dataset, tmp_path / "cache", Plan.quick(), jobs=1)
    assert warm.features_computed == 0
    assert warm.rows == results.rows
    assert [r.key for r in results.rows] == [
        "paper",
        "combined",
        "paper_signature",
        "combined_paper",
        "best_combined",
        "shape",
        "colour",
        "colour_paper_calibration",
        "colour_uncalibrated",
        "stereo",
    ]
    # some rows alone: the same figures as in the full run
    only = run_rows(dataset, tmp_path / "cache", Plan.quick(), ["colour", "paper", "colour"])
    assert only == [results.row("colour"), results.row("paper")]
    table = write_rows(only, dataset, Plan.quick(), 1.0, tmp_path / "rows").read_text()
    assert "| colour only | signature colour;" in table and "| paper configuration |" in table
    for keys in ([], ["best_combined"]):  # studies' rows need the studies
        with pytest.raises(TexrelError, match="rows must be some of"):
            run_rows(dataset, tmp_path / "cache", Plan.quick(), keys)


def test_validation_picks_the_best_candidate_and_never_the_reported_samples(dataset, tmp_path):
    plan = Plan.quick()
    v = validate(dataset, tmp_path / "cache", plan)
    assert len(v.candidates) == 2 * 3 * 3 and v.chosen.mean == max(c.mean for c in v.candidates)
    assert {(c.signature, c.calibration) for c in v.candidates} == {
        (s, c) for s in ("paper", "texrel") for c in ("paper", "linear", None)
    }
    assert all(c.runs == 3 * plan.seeds for c in v.candidates)
    assert v.defaults == {
        "signature": "texrel",
        "forest_depth": FOREST_MAX_DEPTH,
        "calibration": defaults.CALIBRATION,
    }
    assert v.seed == 5 and v.samples == 18 and (v.train_per_object, v.test_per_object) == (4, 2)
    assert Validation.from_json(json.loads(json.dumps(v.to_json()))) == v
    # the same dataset, or another one generated with its seed, shares its samples
    with pytest.raises(TexrelError, match=r"shares its samples with .* validate on another seed"):
        check_disjoint(v, dataset)
    with pytest.raises(TexrelError, match="shares its samples"):
        check_disjoint(replace(v, identity="another"), dataset)
    other = replace(v, identity="another", seed=6)
    check_disjoint(other, dataset)
    with pytest.raises(TexrelError, match="shares its samples"):
        run(dataset, tmp_path / "cache", plan, validation=v)
    chosen = replace(other.chosen, signature="texrel", forest_depth=FOREST_MAX_DEPTH)
    agreeing = replace(other, chosen=replace(chosen, calibration=defaults.CALIBRATION))
    assert agreeing.agrees(DEFAULTS) and not replace(
        agreeing, chosen=replace(chosen, forest_depth=10)
    ).agrees(DEFAULTS)
    text = _validation(agreeing)
    assert any("are the validation's choice" in line for line in text)
    assert sum(line.startswith("| texrel |") for line in text) == 9


def test_view_subsets_come_from_the_dataset_sensors(dataset):
    assert view_subsets(dataset) == [("kinect1",), ("kinect1", "kinect2"), ()]


def test_index_lists_the_single_object_images(dataset):
    index = _index(dataset, None)
    assert len(index) == 18 and {r[2] for r in index} == {1, 4, 52}
    assert {r[3] for r in index} == {"standard", "dark", "bright"}


def test_the_protocol_pools_every_run_and_counts_distinct_samples_without_an_object():
    """Signatures for the fake index: a well separated blob per object, and
    no object found in every 7th sample."""
    from texrel.harness.protocol import _protocol
    from texrel.training import NO_OBJECT

    index = fake_index()
    rng = np.random.default_rng(0)
    y = np.array([r[2] for r in index])
    X = rng.normal(size=(len(y), 8)) + 10.0 * np.eye(8)[y]
    X[::7] = np.nan

    class Signatures:  # what the protocol reads from a feature cache
        def signatures(self, ids, settings, bases=None):
            assert len(ids) == len(index)
            return X

    plan = Plan(train_per_object=20, test_per_object=10, seeds=2)
    result = _protocol(Signatures(), index, Settings(), plan, plan.seeds)
    assert len(result.runs) == 3 * 2 and result.test_samples == len(index)
    missing = np.isnan(X).any(axis=1)
    assert result.test_no_object == missing.sum()  # each sample is tested under its own preset
    assert sum(r.test_no_object for r in result.runs) == 2 * missing.sum()  # two seeds each
    confusion = np.array(result.confusion)
    assert confusion.sum() == sum(r.test_samples for r in result.runs)  # no run dropped
    assert confusion[:, result.labels.index(NO_OBJECT)].sum() == 2 * missing.sum()
    # the found samples are all recognised here, so a run's accuracy (the mean
    # per-object recall) is the mean share of each object's test samples found
    expected = {}
    for held, _, test in protocol_splits(index, 20, 10):
        found = [[k for k in test if y[k] == obj and not missing[k]] for obj in (1, 2, 3, 4)]
        expected[held] = np.mean([len(f) / 10 for f in found])
    for one_run in result.runs:
        assert one_run.accuracy == pytest.approx(expected[one_run.held_out])


def test_a_dataset_without_stereo_has_its_stereo_row_not_measured(kinects_only, tmp_path, capsys):
    from texrel.cli import main

    data = kinects_only
    sample = data.read(4, 0)
    assert len(sample.capture.rgbd_views) == 3 and sample.capture.stereo_pairs() == {}
    assert not has_stereo(data)
    with pytest.raises(TexrelError, match=r"no stereo pairs; it has \[\]"):
        describe(sample.capture, Settings(sensor="stereo"))
    (missing,) = not_measured(data)
    assert (missing.key, missing.why) == ("stereo", "the dataset has no stereo images")
    assert not_measured(data, ["paper", "colour"]) == []
    # the stereo row alone: nothing to compute, and said so
    assert run_rows(data, tmp_path / "cache", Plan.quick(), ["stereo"]) == []
    assert not (tmp_path / "cache").exists()
    out = tmp_path / "rows"
    args = ["--data", str(data.root), "--split", "train", "--out", str(out), "--quick"]
    assert main(["experiment", "rows", *args, "--rows", "stereo"]) == 0
    assert "stereo not measured (the dataset has no stereo images)" in capsys.readouterr().out
    said = "| stereo, the paper's configuration | not measured: the dataset has no stereo images |"
    assert said in (out / "rows.md").read_text()
    stored = json.loads((out / "rows.json").read_text())
    assert stored["rows"] == [] and [m["key"] for m in stored["not_measured"]] == ["stereo"]
    # the paper report lists it so, beside the rows measured
    assert said in "\n".join(_rows_table([], [missing]))
    assert _row("Kinect over stereo", None, 26.0, " pt") == (
        "| Kinect over stereo | not measured | 26.0 pt | |"
    )
