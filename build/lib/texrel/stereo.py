"""Dense stereo depth by semi-global block matching (paper §III-D, [24]).

OpenCV's StereoSGBM on a rectified pair (the right camera a baseline along
the left camera's x axis, same intrinsics and orientation), with the
penalties OpenCV documents, P1 = 8·ch·bs² and P2 = 32·ch·bs² on grey images
(ch = 1). Invalid disparities ((minDisparity − 1)·16, and the leftmost
numDisparities columns) become NaN; depth is z = f·b/d in the left camera.
"""

from __future__ import annotations

import numpy as np

from texrel import defaults as D
from texrel.capture import View
from texrel.errors import TexrelError

__all__ = ["sgbm_depth"]


def _baseline(left: View, right: View) -> float:
    L, R = left.camera, right.camera
    if L.width != R.width or L.height != R.height or not np.allclose(L.K, R.K):
        raise TexrelError(f"stereo pair {L.name}/{R.name}: cameras differ in size or intrinsics")
    if not np.allclose(L.world_from_camera[:3, :3], R.world_from_camera[:3, :3], atol=1e-6):
        raise TexrelError(f"stereo pair {L.name}/{R.name}: not rectified (orientations differ)")
    offset = L.world_from_camera[:3, :3].T @ (R.centre - L.centre)
    if offset[0] <= 0 or np.abs(offset[1:]).max() > 1e-6 * max(offset[0], 1e-9):
        raise TexrelError(f"stereo pair {L.name}/{R.name}: right camera is not along +x of left")
    return float(offset[0])


def sgbm_depth(left: View, right: View) -> np.ndarray:
    """Depth of the left view from a rectified stereo pair.

    Parameters
    ----------
    left, right : View
        Colour views of a rectified pair.

    Returns
    -------
    (H, W) float32 planar depth (m) in the left camera, NaN where SGBM gives
    no disparity.
    """
    import cv2

    baseline = _baseline(left, right)
    bs = D.SGBM_BLOCK_SIZE
    sgbm = cv2.StereoSGBM_create(
        minDisparity=D.SGBM_MIN_DISPARITY,
        numDisparities=D.SGBM_NUM_DISPARITIES,
        blockSize=bs,
        P1=8 * bs * bs,
        P2=32 * bs * bs,
        disp12MaxDiff=D.SGBM_DISP12_MAX_DIFF,
        uniquenessRatio=D.SGBM_UNIQUENESS,
        speckleWindowSize=D.SGBM_SPECKLE_WINDOW,
        speckleRange=D.SGBM_SPECKLE_RANGE,
        mode=cv2.STEREO_SGBM_MODE_SGBM,
    )
    grey = [cv2.cvtColor(np.ascontiguousarray(v.rgb), cv2.COLOR_RGB2GRAY) for v in (left, right)]
    raw = sgbm.compute(*grey)
    disparity = raw.astype(np.float32) / 16.0
    invalid = (raw <= (D.SGBM_MIN_DISPARITY - 1) * 16) | (disparity <= 0)
    invalid[:, : D.SGBM_MIN_DISPARITY + D.SGBM_NUM_DISPARITIES] = True
    with np.errstate(divide="ignore"):
        depth = np.float32(left.camera.K[0, 0] * baseline) / disparity
    depth[invalid] = np.nan
    return depth
