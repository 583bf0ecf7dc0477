"""Physics placement speed on the default cell and object set; prints JSON figures.

Targets: one object <= 50 ms median, a 6-object
table <= 300 ms median. The baseline in the same process is one simulated
second of a lone box in a reset pybullet world, the floor any placement pays.
"""

import json
import time
from pathlib import Path

import numpy as np

from sim.cell import workspace
from sim.config import load_cell
from sim.objects import load_objects
from sim.placement.layouts import place_object, place_table
from sim.placement.physics import Placer

ROOT = Path(__file__).parents[1]


def timed(fn):
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main(seed=0, singles=300, tables=50):
    ws = workspace(load_cell(ROOT / "scenes" / "workcell.toml"))
    objects = load_objects(ROOT / "scenes" / "objects100.toml").objects
    rng = np.random.default_rng(seed)
    with Placer() as placer:
        placer.settle(objects[0], np.eye(3))  # warm caches (hulls, inertia)
        for obj in objects:
            placer.hull(obj)
        one = []
        for k in range(singles):
            obj = objects[k % len(objects)]
            one.append(timed(lambda o=obj: place_object(placer, o, ws, rng)))
        six = []
        for _ in range(tables):
            specs = [objects[i] for i in rng.choice(len(objects), 6, replace=False)]
            six.append(timed(lambda s=specs: place_table(placer, s, ws, rng)))
        import pybullet as pb

        cid = pb.connect(pb.DIRECT)

        def lone_box_second():
            pb.resetSimulation(physicsClientId=cid)
            pb.setGravity(0, 0, -9.81, physicsClientId=cid)
            pb.createMultiBody(
                0, pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=cid), physicsClientId=cid
            )
            shape = pb.createCollisionShape(
                pb.GEOM_BOX, halfExtents=[0.04, 0.03, 0.02], physicsClientId=cid
            )
            pb.createMultiBody(0.1, shape, basePosition=[0, 0, 0.05], physicsClientId=cid)
            for _ in range(240):
                pb.stepSimulation(physicsClientId=cid)

        base = float(np.median([timed(lone_box_second) for _ in range(30)]))
        pb.disconnect(cid)
    one_ms, six_ms = np.median(one) * 1e3, np.median(six) * 1e3
    print(
        json.dumps(
            {
                "single_object_median_ms": round(one_ms, 2),
                "single_object_p90_ms": round(float(np.percentile(one, 90)) * 1e3, 2),
                "table6_median_ms": round(six_ms, 2),
                "table6_max_ms": round(max(six) * 1e3, 2),
                "baseline_lone_box_1s_ms": round(base * 1e3, 2),
                "single_over_baseline": round(one_ms / (base * 1e3), 2),
                "target_single_ms": 50,
                "target_table6_ms": 300,
                "meets_targets": bool(one_ms <= 50 and six_ms <= 300),
            }
        )
    )


if __name__ == "__main__":
    main()
