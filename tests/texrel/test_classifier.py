import numpy as np
import pytest
from sklearn.utils.estimator_checks import parametrize_with_checks

from texrel.classifier import TexletForest
from texrel.defaults import FOREST_MAX_DEPTH
from texrel.front_end import Settings
from texrel.recognize import Model


@parametrize_with_checks([TexletForest(n_estimators=10, random_state=0)])
def test_scikit_learn_estimator_checks(estimator, check):
    check(estimator)


@pytest.fixture
def blobs():
    rng = np.random.default_rng(0)
    centres = rng.normal(size=(6, 64)) * 3
    y = np.repeat(np.arange(1, 7) * 10, 20)
    X = centres[y // 10 - 1] + rng.normal(size=(len(y), 64))
    return X, y


def test_confidence_is_the_share_of_tree_votes(blobs):
    X, y = blobs
    forest = TexletForest(random_state=1).fit(X, y)
    manual = np.zeros((len(X), 6))
    for tree in forest.estimators_:
        leaf = tree.apply(X)  # the leaf's majority among the tree's own classes
        index = tree.classes_[tree.tree_.value[leaf, 0].argmax(axis=1)].astype(int)
        manual[np.arange(len(X)), index] += 1
    assert np.array_equal(forest.predict_proba(X), manual / 100)
    assert np.array_equal(forest.predict(X), forest.classes_[manual.argmax(axis=1)])
    assert (forest.predict(X) == y).mean() > 0.95


def test_trees_follow_the_paper(blobs):
    X, y = blobs
    forest = TexletForest(random_state=2).fit(X, y)
    assert len(forest.estimators_) == 100
    assert forest.max_features_ == 7  # floor(log2 64 + 1); scikit-learn's "log2" gives 6
    for tree in forest.estimators_:
        assert tree.tree_.n_node_samples[0] == 60  # half of 120, drawn without replacement
        assert tree.max_depth == FOREST_MAX_DEPTH and tree.min_samples_split == 5
        assert tree.criterion == "gini"


def test_candidates_and_seeding(blobs):
    X, y = blobs
    a = TexletForest(random_state=3).fit(X, y)
    b = TexletForest(random_state=3).fit(X, y)
    assert np.array_equal(a.predict_proba(X), b.predict_proba(X))
    noisy = X + np.random.default_rng(4).normal(size=X.shape) * 3
    model = Model.from_forest(Settings(), a)
    for row, x in zip(a.predict_proba(noisy), noisy, strict=True):
        cands = model.classify(x).candidates
        shares = [c for _, c in cands]
        assert len(cands) <= 4 and all(c >= 0.25 for c in shares)
        assert shares == sorted(shares, reverse=True)
        assert len(cands) == int((row >= 0.25).sum())


def test_threads_do_not_change_the_forest():
    rng = np.random.default_rng(3)
    X, y = rng.random((200, 20)), rng.integers(0, 5, 200)
    one = TexletForest(n_estimators=20, random_state=1).fit(X, y)
    two = TexletForest(n_estimators=20, random_state=1, n_jobs=2).fit(X, y)
    assert np.array_equal(one.votes(X), two.votes(X))


def test_votes_count_every_tree_when_trees_miss_classes():
    rng = np.random.default_rng(5)
    y = np.repeat(np.arange(20) * 3 + 7, 2)  # two rows per class: a half-sample misses some
    X = rng.normal(size=(len(y), 8)) + y[:, None]
    forest = TexletForest(n_estimators=30, random_state=0).fit(X, y)
    assert any(len(t.classes_) < 20 for t in forest.estimators_)
    votes = forest.votes(X)
    assert (votes.sum(axis=1) == 30).all()
    assert np.array_equal(votes, Model.from_forest(Settings(), forest).votes(X))
    assert (forest.predict(X) == y).mean() > 0.5  # chance is 0.05


def test_a_sample_without_an_object_is_left_out_of_training_and_wrong_in_evaluation(blobs):
    from texrel.training import NO_OBJECT, evaluate, train

    X, y = blobs
    missing = X.copy()
    missing[::10] = np.nan  # 12 of 120 samples where segmentation found nothing
    model = train(missing, y, Settings(), seed=1)
    reference = train(X[~np.isnan(missing).any(axis=1)], y[~np.isnan(missing).any(axis=1)],
                      Settings(), seed=1)  # fmt: skip
    assert all(np.array_equal(a["threshold"], b["threshold"])
               for a, b in zip(model.trees, reference.trees, strict=True))  # fmt: skip
    full = evaluate(model, X, y)
    scores = evaluate(model, missing, y)
    assert full["accuracy"] == 1.0 and full["no_object"] == 0
    assert scores["no_object"] == 12 and scores["samples"] == 120
    # two misses in each object's 20 samples: every recall and the mean lose 10 %
    assert scores["accuracy"] == pytest.approx(0.9)
    assert scores["top_k_accuracy"] == pytest.approx(0.9)
    column = scores["labels"].index(NO_OBJECT)
    assert sum(row[column] for row in scores["confusion"]) == 12


def test_model_votes_equal_the_forests(blobs):
    # the compiled traversal of the packed node tables against scikit-learn's own
    X, y = blobs
    forest = TexletForest(random_state=3).fit(X, y)
    model = Model.from_forest(Settings(), forest)
    shifted = X + np.random.default_rng(4).normal(size=X.shape)  # off the training points too
    for Z in (X, shifted):
        assert np.array_equal(model.votes(Z), np.rint(forest.predict_proba(Z) * 100))
