"""The object signature: which relation histograms, how binned, how smoothed (§III-F, IV-C).

A :class:`FeatureSpec` is a named list of :class:`HistogramSpec` (1 to 3
relations, bins per dimension, σ in bins); the signature of an object is the
concatenation of its normalised, smoothed histograms. :data:`PRESETS` holds
the paper's optimum (§IV-C), ``paper``: colour as three 1D histograms of L, a
and b with 10 bins and σ = 1, shape as the 2D angle–distance histogram with
12 bins (σ = 0.5, which the paper found best though not significantly); its
colour and shape halves alone; and the default, ``texrel``, which adds the 1D
histograms of H, S and V (10 bins, σ = 1) to the paper's: on the simulated
benchmark it is more robust to a held-out light (95.0 against 93.9 % over
the 15 runs of the §IV-B protocol). Every combination the paper sweeps can
be written as a spec.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from texrel.defaults import SIGNATURE
from texrel.errors import TexrelError
from texrel.histograms import normalise, rebin, smooth
from texrel.relations import RELATIONS, relation_histograms

__all__ = ["DEFAULT", "PRESETS", "FeatureSpec", "HistogramSpec"]


@dataclass(frozen=True)
class HistogramSpec:
    """One histogram: ``relations`` (1 to 3 names), ``bins`` per dimension, ``sigma`` in bins."""

    relations: tuple[str, ...]
    bins: int
    sigma: float = 0.0

    def __post_init__(self):
        rel = tuple(self.relations)
        if not 1 <= len(rel) <= 3 or any(r not in RELATIONS for r in rel):
            raise TexrelError(f"histogram relations must be 1-3 of {list(RELATIONS)}, got {rel}")
        if int(self.bins) < 1 or self.sigma < 0:
            raise TexrelError(
                f"histogram {rel}: bins >= 1 and sigma >= 0, got {self.bins}, {self.sigma}"
            )
        object.__setattr__(self, "relations", rel)
        object.__setattr__(self, "bins", int(self.bins))
        object.__setattr__(self, "sigma", float(self.sigma))

    @property
    def name(self) -> str:
        """E.g. ``angle-distance``."""
        return "-".join(self.relations)

    @property
    def size(self) -> int:
        """Number of bins."""
        return self.bins ** len(self.relations)


@dataclass(frozen=True)
class FeatureSpec:
    """A named signature: the histograms it concatenates, in order."""

    name: str
    histograms: tuple[HistogramSpec, ...]

    def __post_init__(self):
        if not self.histograms:
            raise TexrelError(f"feature spec {self.name!r}: needs at least one histogram")
        object.__setattr__(self, "histograms", tuple(self.histograms))

    @property
    def size(self) -> int:
        """Length of the signature vector."""
        return sum(h.size for h in self.histograms)

    def to_dict(self) -> dict:
        """JSON-ready form (round-trips through :meth:`from_dict`)."""
        return {
            "name": self.name,
            "histograms": [
                {"relations": list(h.relations), "bins": h.bins, "sigma": h.sigma}
                for h in self.histograms
            ],
        }

    @staticmethod
    def from_dict(data: dict) -> FeatureSpec:
        """The spec written by :meth:`to_dict`."""
        try:
            return FeatureSpec(
                data["name"],
                tuple(
                    HistogramSpec(tuple(h["relations"]), h["bins"], h.get("sigma", 0.0))
                    for h in data["histograms"]
                ),
            )
        except (KeyError, TypeError) as exc:
            raise TexrelError(f"bad feature spec {data!r} ({exc})") from None

    def groups(self, bases: dict | None = None) -> list[tuple[tuple[str, ...], int]]:
        """The (relations, bins) pair counts the signature is made from: each
        histogram's own bins, or the finer count in ``bases`` (relation tuple
        -> bins, a multiple of the histogram's) that they are summed down from."""
        bases = bases or {}
        out = []
        for h in self.histograms:
            base = bases.get(h.relations, h.bins)
            if base % h.bins:
                raise TexrelError(f"histogram {h.name}: {h.bins} bins do not divide {base}")
            out.append((h.relations, base))
        return out

    def from_counts(self, counts: dict, bases: dict | None = None) -> np.ndarray:
        """Signatures of many objects from their pair counts: each histogram
        rebinned, normalised and smoothed (§III-F, G).

        Parameters
        ----------
        counts : dict (relations, bins) -> (n, bins**d) float
            Pair counts for every group of :meth:`groups` (with ``bases``);
            a row of NaN (no object) gives a row of NaN.
        bases : dict, optional
            As for :meth:`groups`.

        Returns
        -------
        (n, size) float64
        """
        parts = [None] * len(self.histograms)
        for (d, base, bins, sigma), members in _alike(self, tuple(sorted((bases or {}).items()))):
            rows = np.stack([np.asarray(counts[g], np.float64) for _, g in members], axis=1)
            n, m = rows.shape[:2]
            hist = rebin(rows.reshape((n * m,) + (base,) * d), bins, batch=True)
            out = smooth(normalise(hist, batch=True), sigma, batch=True).reshape(n, m, -1)
            for t, (k, _) in enumerate(members):
                parts[k] = out[:, t]
        return np.concatenate(parts, axis=1)

    def signature(self, pts, normals, rgb) -> np.ndarray:
        """The object's feature vector.

        Parameters
        ----------
        pts : (n, 3) float, texlet positions (m).
        normals : (n, 3) float, unit normals.
        rgb : (n, 3) float, sRGB colours in [0, 1].

        Returns
        -------
        (size,) float64
        """
        if len(pts) < 2:
            raise TexrelError(f"a signature needs at least 2 texlets, got {len(pts)}")
        groups = self.groups()
        counts = relation_histograms(pts, normals, rgb, groups)
        rows = {g: c.reshape(1, -1) for g, c in zip(groups, counts, strict=True)}
        return self.from_counts(rows)[0]


@lru_cache(maxsize=64)
def _alike(spec: FeatureSpec, bases: tuple) -> tuple:
    """The histograms of ``spec`` that :meth:`FeatureSpec.from_counts`
    rebins, normalises and smooths at once, those of one shape and σ: per
    (dimensions, bins counted, bins, σ), the (position, group) of each."""
    alike = {}
    for k, (h, group) in enumerate(zip(spec.histograms, spec.groups(dict(bases)), strict=True)):
        alike.setdefault((len(h.relations), group[1], h.bins, h.sigma), []).append((k, group))
    return tuple((key, tuple(members)) for key, members in alike.items())


_COLOUR = tuple(HistogramSpec((c,), 10, 1.0) for c in ("L", "a", "b"))
_HSV = tuple(HistogramSpec((c,), 10, 1.0) for c in ("H", "S", "V"))
_SHAPE = (HistogramSpec(("angle", "distance"), 12, 0.5),)
PRESETS = {
    "paper": FeatureSpec("paper", _COLOUR + _SHAPE),
    "colour": FeatureSpec("colour", _COLOUR),
    "shape": FeatureSpec("shape", _SHAPE),
    "texrel": FeatureSpec("texrel", _COLOUR + _HSV + _SHAPE),
}
DEFAULT = PRESETS[SIGNATURE]
