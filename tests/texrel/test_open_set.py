"""The open-set rule and its choice on dev tables (texrel.harness.open_set)."""

import pytest

from texrel.errors import TexrelError
from texrel.harness.open_set import choose, rates, run
from texrel.pose import OPEN_SET_RULE, Detection, passes_open_set


def _instance(trained, confidence, novelty, height=None, recognised=True, segmented=True):
    return {
        "trained": trained,
        "clustered": True,
        "segmented": segmented,
        "recognised": recognised and trained,
        "confidence": confidence,
        "novelty": novelty,
        "height_error": height,
    }


@pytest.mark.parametrize(
    "cues, rule, passes",
    [
        ((0.5, 1.0, 0.002), (0.3, 2.0, 0.008), True),
        ((0.29, 1.0, 0.002), (0.3, 2.0, 0.008), False),  # vote share below
        ((0.5, 2.01, 0.002), (0.3, 2.0, 0.008), False),  # too novel
        ((0.5, 1.0, 0.009), (0.3, 2.0, 0.008), False),  # too tall or short
        ((0.5, 1.0, 0.009), (0.3, 2.0, None), True),  # no height check
        ((0.5, 1.0, None), (0.3, 2.0, 0.008), True),  # not standing: not judged
        ((0.5, None, None), (0.3, 2.0, 0.008), False),  # not recognised
    ],
)
def test_the_rule_holds_each_cue_against_its_limit(cues, rule, passes):
    assert passes_open_set(*cues, rule) is passes


def test_a_detection_is_known_by_the_same_rule():
    for cues in ((0.9, 1.0, None), (0.2, 1.0, None), (0.9, 3.0, 0.001), (0.9, 1.0, 0.02)):
        det = Detection(5, cues[0], None, 0.0, 0.0, None, None, {}, True, cues[1], cues[2])
        assert det.known is passes_open_set(*cues, OPEN_SET_RULE)
    assert not Detection(None, 0.9, None, 0.0, 0.0, None, None, {}, False).known


def test_rates_count_distractors_trained_and_right_answers():
    pooled = [
        _instance(False, 0.2, 1.0),  # distractor, flagged by its vote share
        _instance(False, 0.9, 0.5),  # distractor, passes
        _instance(True, 0.9, 0.5),  # right, passes
        _instance(True, 0.9, 2.5, recognised=False),  # misrecognised, flagged
        _instance(True, 0.9, 0.5, segmented=False),  # not held whole: not counted
    ]
    r = rates(pooled, (0.3, 2.0, None))
    assert (r["distractors"]["k"], r["distractors"]["n"]) == (1, 2)
    assert (r["trained"]["k"], r["trained"]["n"]) == (1, 2)
    assert (r["right"]["k"], r["right"]["n"]) == (0, 1)


def test_the_choice_flags_most_distractors_within_the_right_answers_allowed():
    # twenty right answers, one of them with a vote share of 0.35; distractors
    # with vote shares 0.32 and 0.45 and novelties 0.8 and 2.2
    right = [_instance(True, 0.9, 0.6)] * 19 + [_instance(True, 0.35, 0.6)]
    distractors = [_instance(False, 0.32, 0.8), _instance(False, 0.45, 2.2)]
    grid = ((0.3, 0.4, 0.5), (1.0, 2.0, 3.0), (None,))
    # 0.4 or 0.5 flags both distractors by vote share or novelty but 1 of 20
    # right answers (5 %); with 5 % allowed, the larger values win the tie
    chosen, scored = choose(right + distractors, grid, most_right=0.05)
    assert chosen == (0.5, 3.0, None) and len(scored) == 9
    # with 2 % allowed only 0.3 stays; novelty 1.0 and 2.0 flag the second
    # distractor alike, 3.0 neither: the larger of the two wins
    chosen, _ = choose(right + distractors, grid, most_right=0.02)
    assert chosen == (0.3, 2.0, None)
    with pytest.raises(TexrelError, match="no rule of the grid flags at most 0 %"):
        choose([_instance(True, 0.1, 0.6)], grid, most_right=0.0)


def test_dev_and_test_tables_must_differ(tmp_path):
    with pytest.raises(TexrelError, match="the test tables are the dev tables"):
        run(tmp_path, tmp_path, None, tmp_path / "out")
    assert not (tmp_path / "out").exists()
