"""The demo's report speaks of every segmentation method it runs."""

import pytest

from sim.demo import _segmented
from texrel.defaults import SEGMENTATIONS


@pytest.mark.parametrize("method", SEGMENTATIONS)
def test_every_segmentation_method_has_its_sentence(method):
    seg = {"method": method, "correct": 3, "instances": 4, "clusters": 5, "merged": 1, "split": 0}
    sentence = _segmented("touching", {"segmentation": seg})
    assert sentence.startswith("Segmentation of the touching tables (")
    assert sentence.endswith(
        "3 of 4 objects segmented correctly, 5 clusters, 1 merged, 0 split objects."
    )


def test_pose_recall_is_over_every_trained_instance_and_labels_the_conditional_one():
    from sim.demo import _recall

    metrics = {
        "recall_over_all_instances": 0.5,
        "trained_instances": 8,
        "pose": {"count": 5, "recall": 0.8},
    }
    assert _recall(metrics) == (
        "ADD(-S) recall 50.0 % at 0.1 d of 8 trained instances (80.0 % of the 5 recognised right)"
    )
