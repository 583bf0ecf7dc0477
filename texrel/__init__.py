"""texrel: multi-view object instance recognition from 3D texlet relations.

The library works on :class:`~texrel.capture.Capture` objects, whether they
come from a real work cell or from the simulator (the ``sim`` package of
the texrel-sim distribution); it never imports ``sim``. The core reads a
capture to a label and a pose (``capture``, ``colour``, ``segmentation``,
``texlets``, ``relations``, ``histograms``, ``features``, ``front_end``,
``classifier``, ``voting``, ``recognize``, ``registration``, ``pose``,
``metrics``, ``bop``); :mod:`texrel.harness` is the
paper's evaluation on top of it.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
