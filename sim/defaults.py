"""Tolerances and defaults of the sim package, in one place."""

__all__ = [
    "ANGULAR_DAMPING",
    "ANGULAR_REST",
    "COLLISION_MARGIN",
    "DENSITY",
    "DROP_HEIGHT",
    "FRICTION",
    "LINEAR_REST",
    "MAX_DIMENSION_MM",
    "MAX_HULL_VERTICES",
    "MAX_SETTLE_TIME",
    "MIN_DIMENSION_MM",
    "MIN_SETTLE_TIME",
    "PLACEMENT_ATTEMPTS",
    "REST_STEPS",
    "ROLLING_FRICTION",
    "ROUND_SECTIONS",
    "SPHERE_SUBDIVISIONS",
    "SYMMETRY_TOL_MM",
    "TABLE_ATTEMPTS",
    "TABLE_GAP",
    "TIME_STEP",
]

# Object meshes (millimetres)
ROUND_SECTIONS = 64  # facets around cylinders, cones, tubes, tori
SPHERE_SUBDIVISIONS = 3  # icosphere level (642 vertices)
MIN_DIMENSION_MM = 1.0  # smallest extent an object may have
MAX_DIMENSION_MM = 300.0  # largest extent: the distance relation spans 0-300 mm (§IV-C)
SYMMETRY_TOL_MM = 1.0  # a declared symmetry must map the surface onto itself within this

# Physics placement (SI units)
TIME_STEP = 1.0 / 240.0  # s
DENSITY = 700.0  # kg/m³, plastic and wood parts
FRICTION = 0.6  # lateral friction of objects and table
ROLLING_FRICTION = 1e-3  # lets balls and cylinders come to rest (m)
ANGULAR_DAMPING = 0.04  # Bullet's default; linear damping is 0 so free fall is exact
COLLISION_MARGIN = 2e-4  # m; Bullet's default leaves convex hulls hovering ~1 mm
DROP_HEIGHT = 0.005  # m between the lowest point and the table when released
LINEAR_REST = 0.005  # m/s: at rest below this speed ...
ANGULAR_REST = 0.05  # rad/s: ... and this angular speed ...
REST_STEPS = 10  # ... for this many consecutive steps
MIN_SETTLE_TIME = 0.1  # s simulated before rest is tested
MAX_SETTLE_TIME = 4.0  # s simulated at most
MAX_HULL_VERTICES = 256  # collision hull vertices kept per object
PLACEMENT_ATTEMPTS = 200  # spots tried per object of a table before starting over
TABLE_ATTEMPTS = 20  # fresh arrangements tried before a table is declared impossible
TABLE_GAP = 0.02  # m, least gap between the footprints of two objects on a table
