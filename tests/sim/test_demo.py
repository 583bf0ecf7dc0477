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
