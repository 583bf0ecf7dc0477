import pytest

from texrel.errors import TexrelError
from texrel.harness.robustness import groups, share, wilson


def test_wilson_interval_matches_the_published_examples():
    # Newcombe (1998), Statistics in Medicine 17:857, Table I: 81/263 -> 0.2553-0.3662,
    # 15/148 -> 0.0624-0.1605, 0/20 -> 0-0.1611
    assert wilson(81, 263) == pytest.approx((0.2553, 0.3662), abs=1e-4)
    assert wilson(15, 148) == pytest.approx((0.0624, 0.1605), abs=1e-4)
    assert wilson(0, 20) == pytest.approx((0.0, 0.1611), abs=1e-4)
    # the bounds at no and at every success are 0 and 1 exactly (never -0 in a report)
    assert wilson(0, 72)[0] == 0.0 and str(wilson(0, 72)[0]) == "0.0" and wilson(9, 9)[1] == 1.0


def test_share_counts_and_brackets_its_estimate():
    s = share([True, False, True, True])
    assert (s["k"], s["n"], s["share"]) == (3, 4, 0.75) and s["low"] < 0.75 < s["high"]
    assert share([])["share"] is None


def test_groups_are_the_dataset_or_its_sub_datasets(tmp_path):
    for name in ("touching", "separated"):
        (tmp_path / "sets" / name / "test").mkdir(parents=True)
    (tmp_path / "sets" / "notes").mkdir()
    assert list(groups(tmp_path / "sets")) == ["separated", "touching"]
    assert groups(tmp_path / "sets" / "touching") == {"touching": tmp_path / "sets" / "touching"}
    with pytest.raises(TexrelError, match="notes: no dataset of tables"):
        groups(tmp_path / "sets" / "notes")
    with pytest.raises(TexrelError, match="none: not a folder"):
        groups(tmp_path / "none")


def test_conditions_group_texts_by_value_and_numbers_by_terciles():
    from texrel.dataset import _scalars
    from texrel.harness.robustness import _conditions

    recorded = {"spectrum": "FL11", "table_wear": {"amount": 0.2}, "lights": [1, 2], "on": True}
    assert dict(_scalars(recorded)) == {"spectrum": "FL11", "table_wear.amount": 0.2}
    instances = [
        {"lighting": "standard", "conditions": {"spectrum": s, "t": t, "same": 1.0}}
        for s, t in zip("ABABAB", (1.0, 2.0, 3.0, 4.0, 5.0, 6.0), strict=True)
    ]
    labels = _conditions(instances)
    assert set(labels) == {"lighting", "spectrum", "t"}  # "same" never varies
    assert [labels["spectrum"](i) for i in instances] == list("ABABAB")
    # terciles of 1..6 are 2.67 and 4.33
    assert [labels["t"](i) for i in instances] == ["low"] * 2 + ["middle"] * 2 + ["high"] * 2
    assert labels["t"]({"lighting": "dark"}) == "unknown"
