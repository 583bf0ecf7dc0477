"""Physics placement of objects on the table (paper §IV-A random poses, §V tables).

:mod:`~sim.placement.physics` settles objects in pybullet;
:mod:`~sim.placement.geometry` measures posed objects (footprints, distances
between surfaces); :mod:`~sim.placement.visibility` tells how much of an
object a camera sees past others; :mod:`~sim.placement.layouts` composes
tables of resting objects (:func:`~sim.placement.layouts.place_table`).
"""

__all__: list[str] = []
