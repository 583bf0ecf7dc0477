"""Tolerances and defaults of the texrel package, in one place."""

__all__ = ["DISC_ANGLES", "DISC_TOL", "GRID_STEP", "ROTATION_TOL"]

ROTATION_TOL = 1e-6  # |RᵀR − I| and bottom-row tolerance of a rigid transform
GRID_STEP = 0.002  # metres between workspace grid samples on the table
DISC_ANGLES = 1440  # samples per circle when searching the largest workspace disc
DISC_TOL = 1e-5  # metres, bisection tolerance of the workspace disc radius
