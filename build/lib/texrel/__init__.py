"""texrel: multi-view object instance recognition from 3D texlet relations.

The library works on :class:`~texrel.capture.Capture` objects, whether they
come from a real work cell or from the simulator in the ``sim`` package; it
never imports ``sim``.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
