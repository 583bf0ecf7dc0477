"""Time the workspace computation of the default cell; prints JSON figures.

The baseline in the same run is a plain loop projecting the same grid points
through the three cameras, so the ratio shows what the membership test adds.
"""

import json
import time
from pathlib import Path

import numpy as np

from sim.cell import workspace
from sim.config import load_cell
from texrel.defaults import GRID_STEP

SCENE = Path(__file__).parents[1] / "scenes" / "workcell.toml"


def best_of(fn, repeats=5):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main():
    spec = load_cell(SCENE)
    t_grid, ws = best_of(lambda: workspace(spec))
    t_disc, radius = best_of(ws.disc_radius)
    gx, gy = np.meshgrid(ws.xs, ws.ys)
    pts = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    t_proj, _ = best_of(lambda: [cam.project(pts) for cam in spec.rgbd_cameras()])
    print(
        json.dumps(
            {
                "grid_step_m": GRID_STEP,
                "grid_points": int(gx.size),
                "workspace_s": round(t_grid, 4),
                "disc_radius_s": round(t_disc, 4),
                "projection_only_s": round(t_proj, 4),
                "workspace_over_projection": round(t_grid / t_proj, 2),
                "points_per_s": round(gx.size * len(spec.heads) / t_grid),
                "area_m2": round(ws.area, 4),
                "disc_radius_m": round(radius, 4),
            }
        )
    )


if __name__ == "__main__":
    main()
