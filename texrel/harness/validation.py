"""How the project's defaults are chosen: the validation on another dataset.

The project's defaults (signature with HSV, forest depth, calibration
method; :data:`DEFAULTS`) are chosen by :func:`validate` on another
dataset, every candidate under the §IV-B protocol
(:mod:`texrel.harness.protocol`); :func:`texrel.harness.experiment.run`
carries that validation into its results after checking
(:func:`check_disjoint`) that it saw none of the reported samples.
"""

from __future__ import annotations

from texrel.dataset import BopDataset
from texrel.defaults import CALIBRATION, FOREST_MAX_DEPTH, FOREST_PAPER_DEPTH
from texrel.errors import TexrelError
from texrel.features import DEFAULT, PRESETS
from texrel.front_end import Settings
from texrel.harness.features_cache import FeatureCache
from texrel.harness.protocol import PROTOCOL, _index, _protocol, protocol_splits
from texrel.harness.results import Candidate, Plan, Validation
from texrel.harness.studies import _bases

__all__ = ["DEFAULTS", "check_disjoint", "validate"]

# what `validate` compares (None: no calibration)
VALIDATION_SIGNATURES = ("paper", "texrel")
VALIDATION_CALIBRATIONS = ("paper", "linear", None)
VALIDATION_DEPTHS = (FOREST_PAPER_DEPTH, 20, 30)
DEFAULTS = {"signature": DEFAULT.name, "forest_depth": FOREST_MAX_DEPTH, "calibration": CALIBRATION}


def validate(dataset: BopDataset, cache_folder, plan: Plan, jobs: int = 1, log=None) -> Validation:
    """Choose the defaults that depart from the paper on a validation
    dataset: every combination of the signature (the paper's, ``texrel``
    with HSV), forest depth and calibration (the paper's, linear, none)
    under the §IV-B protocol, with the plan's samples and seeds. The
    candidates are listed with the paper's values first, so that a tie keeps
    the paper's value.

    Run it on a dataset that shares no sample with the one the experiments
    report on (another generation seed); :func:`texrel.harness.experiment.run`
    checks that.
    """
    with FeatureCache(cache_folder, dataset, jobs, log) as cache:
        index = _index(dataset, plan.objects)
        objects = len({r[2] for r in index})
        splits = protocol_splits(index, plan.train_per_object, plan.test_per_object)
        bases = _bases(plan)
        ids = [(r[0], r[1]) for r in index]
        rels = [(h.relations, bases[h.relations]) for h in DEFAULT.histograms]
        for calibration in VALIDATION_CALIBRATIONS:
            cache.counts(ids, "kinect", (), calibration, rels)
        candidates = []
        for name in VALIDATION_SIGNATURES:
            for calibration in VALIDATION_CALIBRATIONS:
                settings = Settings(
                    spec=PRESETS[name],
                    calibrate=calibration is not None,
                    calibration=calibration or CALIBRATION,
                )
                for depth in VALIDATION_DEPTHS:
                    r = _protocol(cache, index, settings, plan, plan.seeds, bases, depth)
                    scores = (r.mean, r.std, len(r.runs), r.test_no_object)
                    candidates.append(Candidate(name, depth, calibration, *scores))
                    if log:
                        what = f"{name}, depth {depth}, calibration {calibration}"
                        log(f"validation, {what}: {100 * r.mean:.1f} ± {100 * r.std:.1f} %")
    return Validation(
        dataset=str(dataset.root),
        identity=dataset.identity(),
        seed=dataset.seed(),
        samples=len(index),
        objects=objects,
        protocol=PROTOCOL,
        # what the dataset held of what the plan asked
        train_per_object=min(len(train) for _, train, _ in splits) // objects,
        test_per_object=min(len(test) for _, _, test in splits) // objects,
        seeds=plan.seeds,
        candidates=candidates,
        chosen=max(candidates, key=lambda c: c.mean),
        defaults=DEFAULTS,
    )


def check_disjoint(validation: Validation, dataset: BopDataset) -> None:
    """Raise when ``validation`` ran on ``dataset`` or on a dataset generated
    with the same seed (the same samples)."""
    seed = dataset.seed()
    if validation.identity == dataset.identity() or (seed is not None and seed == validation.seed):
        raise TexrelError(
            f"the validation ran on {validation.dataset} (seed {validation.seed}), which shares "
            f"its samples with {dataset.root} (seed {seed}): validate on another seed"
        )
