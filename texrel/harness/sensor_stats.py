"""Depth statistics of RGBD views, real or simulated, by one procedure (paper §III-B).

What a depth sensor delivers on objects on a table, measured the same way on
any view, so that a simulated Kinect can be held against a real one:

- **valid shares**: of object regions (the object pixels that have depth,
  closed with a ``STATS_CLOSING`` square: the holes inside an object) per
  sRGB luma bin of the pixel, and of the table's own region (its pixels
  with depth, closed the same way, away from objects); and per whole
  silhouette where the masks do not come from the depth (a simulator's);
  objects may be left out of these (those a BOP dataset declares to absorb
  the projector's light, its models' ``ir_reflectance``, which a real set
  may lack), and are then kept off the table as any object;
- **table noise** on ``STATS_TILE``-pixel tiles of table: the standard
  deviation of the depth's residual from a plane fitted to the tile, its
  autocorrelation at lags of 1, 2, 4 and 8 px along rows, and the
  quantisation step (the median gap between the tile's distinct depths),
  each by the tile's distance bin; σ and step are read at the bin's centre
  distance from each tile's figure over z² (both grow as z²);
- **edges**: along rows, the width of the invalid band between a nearer and
  a farther surface (``STATS_EDGE_JUMP`` apart), on each side, and the share
  of flying pixels (a depth more than ``STATS_FLYING`` from both sides of
  such a step, within ``STATS_EDGE_REACH`` px).

Every figure pools its counts over the views given; tile figures are the
median over the tiles of a bin, with their count.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import asdict, dataclass, field

import cv2
import numpy as np

from texrel.capture import View
from texrel.defaults import (
    STATS_BANDS,
    STATS_CLOSING,
    STATS_DISTANCE_BINS,
    STATS_EDGE_JUMP,
    STATS_EDGE_REACH,
    STATS_FLYING,
    STATS_LAGS,
    STATS_LUMA_BINS,
    STATS_MIN_TILES,
    STATS_OBJECT_MARGIN,
    STATS_TABLE_BAND,
    STATS_TILE,
    STATS_TILE_FILL,
)
from texrel.errors import TexrelError
from texrel.table import fit_plane

__all__ = [
    "SensorStats",
    "ViewCounts",
    "compare",
    "declared_ir_black",
    "measure",
    "measure_view",
    "plot",
    "pool",
    "read_views",
    "table_markdown",
]

LUMA_WEIGHTS = np.array([0.2126, 0.7152, 0.0722])  # Rec. 709 luma of sRGB values


@dataclass
class ViewCounts:
    """One view's raw counts and per-tile figures (summed and pooled by :func:`pool`)."""

    luma_region: np.ndarray  # (bins,) object-region pixels per luma bin
    luma_valid: np.ndarray  # (bins,) of them with depth
    table_region: int
    table_valid: int
    silhouettes: list[float]  # per instance: share of its mask with depth
    tiles: list[tuple[float, float, tuple[float, ...], float]]  # (z, σ, acf, step)
    bands: dict[str, list[int]]  # "near_right" / "near_left": invalid run widths
    edge_pixels: int
    flying_pixels: int


@dataclass
class SensorStats:
    """The pooled statistics of a set of views (JSON-able through :meth:`as_dict`)."""

    views: int
    luma_bins: list[tuple[int, int]]
    object_valid: list[float | None]  # per luma bin
    object_pixels: list[int]
    table_valid: float | None
    silhouette_valid: dict[str, float | None]  # min, median, max; None when not measurable
    distance_bins: list[tuple[float, float]]
    tiles: list[int]  # per distance bin
    sigma_mm: list[float | None]
    acf: list[list[float] | None]  # per distance bin, at STATS_LAGS
    step_mm: list[float | None]
    band_px: dict[str, float | None]  # median invalid-band width per side
    band_runs: dict[str, int]
    flying: float | None
    lags: tuple[int, ...] = field(default=STATS_LAGS)
    left_out: list[int] = field(default_factory=list)  # object ids not in the object statistics

    def as_dict(self) -> dict:
        return asdict(self)


def _luma(rgb: np.ndarray) -> np.ndarray:
    return np.asarray(rgb, np.float64) @ LUMA_WEIGHTS


def _close(mask: np.ndarray, size: int) -> np.ndarray:
    kernel = np.ones((size, size), np.uint8)
    return cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_CLOSE, kernel).astype(bool)


def _dilate(mask: np.ndarray, px: int) -> np.ndarray:
    kernel = np.ones((2 * px + 1, 2 * px + 1), np.uint8)
    return cv2.dilate(mask.astype(np.uint8), kernel).astype(bool)


def _tile_figures(pts: np.ndarray, z: np.ndarray, ok: np.ndarray, rays: np.ndarray):
    """(σ m, acf at STATS_LAGS, step m) of one tile: (t, t, 3) points, (t, t) z,
    (t, t) bool valid, (t, t, 3) rays with z = 1."""
    p = pts[ok]
    centre = p.mean(axis=0)
    normal = np.linalg.svd(p - centre, full_matrices=False)[2][2]
    with np.errstate(divide="ignore", invalid="ignore"):
        plane_z = (normal @ centre) / (rays @ normal)
    r = np.where(ok, z - plane_z, np.nan)
    r -= np.nanmean(r)
    var = np.nanmean(r * r)
    acf = []
    for lag in STATS_LAGS:
        prod = r[:, :-lag] * r[:, lag:]
        acf.append(float(np.nanmean(prod) / var) if np.isfinite(prod).any() else np.nan)
    levels = np.unique(np.round(z[ok], 6))
    gaps = np.diff(levels)
    step = float(np.median(gaps)) if len(gaps) else np.nan
    return float(np.sqrt(var)), tuple(acf), step


def _edges(depth: np.ndarray) -> tuple[dict[str, list[int]], int, int]:
    """Invalid runs between two surfaces along rows, and flying pixels at steps."""
    bands: dict[str, list[int]] = {"near_right": [], "near_left": []}
    ok = np.isfinite(depth)
    for i in range(depth.shape[0]):
        row, valid = depth[i], ok[i]
        idx = np.flatnonzero(valid)
        if len(idx) < 2:
            continue
        gap = np.diff(idx)
        for k in np.flatnonzero(gap > 1):
            a, b = idx[k], idx[k + 1]
            za, zb = row[a], row[b]
            if abs(za - zb) > STATS_EDGE_JUMP:
                bands["near_right" if zb < za else "near_left"].append(int(b - a - 1))
    # flying pixels: a valid pixel between two valid neighbours STATS_EDGE_REACH
    # away on each side that differ by more than the jump, far from both
    s = STATS_EDGE_REACH
    left, mid, right = depth[:, : -2 * s], depth[:, s:-s], depth[:, 2 * s :]
    with np.errstate(invalid="ignore"):
        edge = np.isfinite(left) & np.isfinite(mid) & np.isfinite(right)
        edge &= np.abs(left - right) > STATS_EDGE_JUMP
        far = (np.abs(mid - left) > STATS_FLYING) & (np.abs(mid - right) > STATS_FLYING)
    return bands, int(edge.sum()), int((edge & far).sum())


def measure_view(
    view: View, objects: np.ndarray | None, masks_from_depth: bool, seed: int = 0
) -> ViewCounts:
    """One RGBD view's counts.

    Parameters
    ----------
    view : View
        ``rgbd``; its camera's intrinsics lift the depth.
    objects : (H, W) int or None
        Instance map: 0 no object, > 0 an object, < 0 an object left out of
        the object statistics (still kept off the table); None: no object
        statistics.
    masks_from_depth : bool
        The masks cover only pixels with depth (a real capture's labels):
        whole-silhouette shares are then not measurable.
    seed : int
        Seeds the table's plane fit.
    """
    if view.depth is None:
        raise TexrelError(f"view {view.name!r}: has no depth")
    depth = view.depth.astype(np.float64)
    h, w = depth.shape
    ok = np.isfinite(depth)
    inst = np.zeros((h, w), np.int64) if objects is None else np.asarray(objects, np.int64)
    if inst.shape != (h, w):
        raise TexrelError(f"view {view.name!r}: object map shape {inst.shape} != {(h, w)}")
    has = inst > 0
    region = _close(has & ok, STATS_CLOSING) & (inst >= 0)
    bins = np.digitize(_luma(view.rgb), [b[1] for b in STATS_LUMA_BINS[:-1]])
    luma_region = np.bincount(bins[region], minlength=len(STATS_LUMA_BINS))
    luma_valid = np.bincount(bins[region & ok], minlength=len(STATS_LUMA_BINS))
    silhouettes = []
    if not masks_from_depth:
        for k in np.unique(inst[has]):
            m = inst == k
            silhouettes.append(float(ok[m].mean()))
    # the table: valid points near the dominant plane of what is not an object
    rays = view.camera.rays("camera")
    pts = rays * depth[..., None]
    away = ~_dilate((inst != 0) | region, STATS_OBJECT_MARGIN)
    cand = ok & away
    table = np.zeros((h, w), bool)
    if cand.sum() >= 3:
        normal, d = fit_plane(pts[cand], np.random.default_rng(seed))
        with np.errstate(invalid="ignore"):
            table = cand & (np.abs(pts @ normal + d) <= STATS_TABLE_BAND)
    table_region = _close(table, STATS_CLOSING) & away
    tiles = []
    t = STATS_TILE
    for i in range(0, h - t + 1, t):
        for j in range(0, w - t + 1, t):
            tok = table[i : i + t, j : j + t]
            inside = table_region[i : i + t, j : j + t]
            if inside.mean() < STATS_TILE_FILL or tok.sum() < 3:
                continue
            z = depth[i : i + t, j : j + t]
            sigma, acf, step = _tile_figures(
                pts[i : i + t, j : j + t], z, tok, rays[i : i + t, j : j + t]
            )
            tiles.append((float(np.median(z[tok])), sigma, acf, step))
    bands, edge, flying = _edges(depth)
    return ViewCounts(
        luma_region,
        luma_valid,
        int(table_region.sum()),
        int((table_region & ok).sum()),
        silhouettes,
        tiles,
        bands,
        edge,
        flying,
    )


def _share(num, den):
    return float(num / den) if den else None


def pool(counts: list[ViewCounts]) -> SensorStats:
    """The statistics of the views whose counts are given."""
    if not counts:
        raise TexrelError("sensor statistics: no views")
    region = sum(c.luma_region for c in counts)
    valid = sum(c.luma_valid for c in counts)
    sil = [s for c in counts for s in c.silhouettes]
    tiles = [tile for c in counts for tile in c.tiles]
    n, sigma, acf, step = [], [], [], []
    for lo, hi in STATS_DISTANCE_BINS:
        sel = [tile for tile in tiles if lo <= tile[0] < hi]
        n.append(len(sel))
        if not sel:
            sigma.append(None), acf.append(None), step.append(None)
            continue
        # both scale with z²: read at the bin's centre, whatever the tiles' spread in it
        z2 = ((lo + hi) / 2) ** 2
        sigma.append(float(np.median([s[1] / s[0] ** 2 for s in sel]) * z2 * 1000))
        acf.append([float(v) for v in np.nanmedian([s[2] for s in sel], axis=0)])
        step.append(float(np.nanmedian([s[3] / s[0] ** 2 for s in sel]) * z2 * 1000))
    runs = {side: [r for c in counts for r in c.bands[side]] for side in counts[0].bands}
    edge = sum(c.edge_pixels for c in counts)
    return SensorStats(
        views=len(counts),
        luma_bins=list(STATS_LUMA_BINS),
        object_valid=[_share(v, r) for v, r in zip(valid, region, strict=True)],
        object_pixels=[int(r) for r in region],
        table_valid=_share(sum(c.table_valid for c in counts), sum(c.table_region for c in counts)),
        silhouette_valid=(
            {"min": min(sil), "median": float(np.median(sil)), "max": max(sil)}
            if sil
            else {"min": None, "median": None, "max": None}
        ),
        distance_bins=list(STATS_DISTANCE_BINS),
        tiles=n,
        sigma_mm=sigma,
        acf=acf,
        step_mm=step,
        band_px={s: (float(np.median(r)) if r else None) for s, r in runs.items()},
        band_runs={s: len(r) for s, r in runs.items()},
        flying=_share(sum(c.flying_pixels for c in counts), edge),
    )


def compare(reference: SensorStats, stats: SensorStats) -> list[dict]:
    """Each statistic of ``stats`` against ``reference`` within its band
    (:data:`~texrel.defaults.STATS_BANDS`).

    Returns
    -------
    list of dict: ``statistic``, ``reference``, ``value``, ``band`` (text),
    ``ok`` (True, False, or None where either side has no figure or a
    distance bin has fewer than ``STATS_MIN_TILES`` tiles on either side).
    """
    rows = []

    def add(name, ref, val, kind, judged=True):
        tol = STATS_BANDS[kind]
        missing = ref is None or val is None or not np.isfinite(ref) or not np.isfinite(val)
        if missing or not judged:
            ok = None
        elif kind in ("sigma", "step"):
            ok = abs(val - ref) <= tol * abs(ref)
        else:
            ok = abs(val - ref) <= tol
        band = f"±{tol:.0%}" if kind in ("sigma", "step") else f"±{tol:g}"
        rows.append({"statistic": name, "reference": ref, "value": val, "band": band, "ok": ok})

    pairs = zip(reference.luma_bins, reference.object_valid, stats.object_valid, strict=True)
    for (lo, hi), r, v in pairs:
        add(f"object valid, luma {lo}-{hi}", r, v, "valid")
    add("table valid", reference.table_valid, stats.table_valid, "valid")
    for k, (lo, hi) in enumerate(reference.distance_bins):
        where = f"{lo:g}-{hi:g} m"
        judged = min(reference.tiles[k], stats.tiles[k]) >= STATS_MIN_TILES
        add(f"table σ (mm), {where}", reference.sigma_mm[k], stats.sigma_mm[k], "sigma", judged)
        ra, va = reference.acf[k], stats.acf[k]
        for i, lag in enumerate(reference.lags):
            add(
                f"autocorrelation lag {lag}, {where}",
                None if ra is None else ra[i],
                None if va is None else va[i],
                "acf",
                judged,
            )
        step = (reference.step_mm[k], stats.step_mm[k])
        add(f"quantisation step (mm), {where}", *step, "step", judged)
    return rows


def read_views(
    path, limit: int | None = None, leave_out: frozenset[int] = frozenset()
) -> Iterator[tuple[View, np.ndarray, bool]]:
    """The RGBD views of a source (:func:`texrel.sources.read_captures`) with
    their object maps and whether those come from the depth.

    Parameters
    ----------
    path : str or Path
    limit : int or None
        Read at most this many captures (PCD files or BOP images).
    leave_out : set of int
        Object ids whose instances are marked -1 in the maps (left out of
        the object statistics; sources that name their objects).
    """
    from texrel.sources import read_captures

    for source in read_captures(path, limit):
        out = [k + 1 for k, i in enumerate(source.obj_ids or ()) if i in leave_out]
        for view in source.capture.rgbd_views:
            masks = source.masks or {}
            mask = masks.get(view.name)
            if mask is None and source.from_depth:
                mask = np.zeros(view.depth.shape, np.int32)  # a PCD without labels
            if mask is not None and out:
                mask = np.where(np.isin(mask, out), -1, mask)
            yield view, mask, source.from_depth


def declared_ir_black(path, below: float) -> frozenset[int]:
    """The object ids whose ``models_info.json`` entry declares an
    ``ir_reflectance`` below ``below`` (none for a source without models)."""
    from texrel.bop import models_info_path, read_json

    info = models_info_path(path)
    if not info.is_file():
        return frozenset()
    entries = read_json(info)
    return frozenset(int(k) for k, e in entries.items() if e.get("ir_reflectance", 1.0) < below)


def measure(path, limit: int | None = None, ir_black: float | None = None) -> SensorStats:
    """The pooled statistics of a source (:func:`read_views`).

    Parameters
    ----------
    path : str or Path
    limit : int or None
        Read at most this many captures.
    ir_black : float or None
        Leave the objects declared below this near-infrared reflectance
        (:func:`declared_ir_black`) out of the object statistics.
    """
    if ir_black is not None and not 0.0 < ir_black < 1.0:
        raise TexrelError(f"ir_black: must be between 0 and 1, got {ir_black}")
    leave_out = frozenset() if ir_black is None else declared_ir_black(path, ir_black)
    views = read_views(path, limit, leave_out)
    counts = [measure_view(v, m, from_depth) for v, m, from_depth in views]
    if not counts:
        raise TexrelError(f"{path}: has no RGBD views")
    stats = pool(counts)
    stats.left_out = sorted(leave_out)
    return stats


def _fmt(v, digits=2) -> str:
    return "–" if v is None or not np.isfinite(v) else f"{v:.{digits}f}"


def table_markdown(stats: dict[str, SensorStats], reference: str) -> str:
    """A markdown table: one row per statistic, one column per source, and
    for each source but the reference whether it lies in the band."""
    others = [name for name in stats if name != reference]
    rows = {name: compare(stats[reference], stats[name]) for name in others}
    base = compare(stats[reference], stats[reference])
    head = ["statistic", "band", reference]
    for name in others:
        head += [name, "in band"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    mark = {True: "yes", False: "**no**", None: "–"}
    for i, row in enumerate(base):
        if all(rows[n][i]["value"] is None for n in others) and row["reference"] is None:
            continue
        digits = 3 if row["statistic"].startswith(("object", "table valid")) else 2
        cells = [row["statistic"], row["band"], _fmt(row["reference"], digits)]
        for name in others:
            cells += [_fmt(rows[name][i]["value"], digits), mark[rows[name][i]["ok"]]]
        lines.append("| " + " | ".join(cells) + " |")
    extra = [
        "silhouette valid (min / median / max)",
        "invalid band px (near right / left)",
        "flying pixels at steps",
        "table tiles per distance bin",
        "objects left out of the object statistics",
        "views",
    ]
    lines += ["", "| " + " | ".join(["statistic", *stats]) + " |", "|" + "---|" * (len(stats) + 1)]
    for label in extra:
        cells = [label]
        for st in stats.values():
            if label.startswith("silhouette"):
                sv = st.silhouette_valid
                cells.append(" / ".join(_fmt(sv[k]) for k in ("min", "median", "max")))
            elif label.startswith("invalid"):
                cells.append(
                    " / ".join(_fmt(st.band_px[k], 1) for k in ("near_right", "near_left"))
                )
            elif label.startswith("flying"):
                cells.append(_fmt(st.flying, 3))
            elif label.startswith("table tiles"):
                cells.append(" ".join(str(n) for n in st.tiles))
            elif label.startswith("objects left out"):
                cells.append(", ".join(map(str, st.left_out)) or "none")
            else:
                cells.append(str(st.views))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot(stats: dict[str, SensorStats], path) -> None:
    """σ, autocorrelation and valid shares of every source, side by side (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for name, st in stats.items():
        mids = [(lo + hi) / 2 for lo, hi in st.distance_bins]
        sig = [np.nan if v is None else v for v in st.sigma_mm]
        axes[0].plot(mids, sig, "o-", label=name)
        acf = [a for a in st.acf if a is not None]
        if acf:
            axes[1].plot(st.lags, np.median(acf, axis=0), "o-", label=name)
        share = [np.nan if v is None else v for v in st.object_valid]
        axes[2].plot(range(len(share)), share, "o-", label=name)
    axes[0].set(xlabel="distance (m)", ylabel="table σ (mm)", title="depth noise")
    axes[1].set(xlabel="lag (px)", ylabel="autocorrelation", title="along rows")
    axes[2].set(
        xticks=range(len(STATS_LUMA_BINS)),
        xticklabels=[f"{lo}-{hi}" for lo, hi in STATS_LUMA_BINS],
        xlabel="sRGB luma",
        ylabel="share with depth",
        title="object regions",
        ylim=(0, 1.02),
    )
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
