"""FPFH (Rusu, Blodow & Beetz, ICRA 2009) over a rectangle's points, the alternative to VFH the thesis compares.

open3d's ``compute_fpfh_feature`` gives a 33-bin FPFH per point (three 11-bin histograms of the θ, α, φ pair
angles, each scaled to 100) from neighbours within ``FPFH_RADIUS_M`` (at most ``FPFH_MAX_NN`` = 50, the thesis's
neighbourhood size). We average the per-point FPFHs over the rectangle's points and scale the result to sum to 1,
so a rectangle gets a fixed-length 33-value histogram whatever its number of points. The normals are ours
(:mod:`app.core.features.surface`), passed to open3d rather than re-estimated. Fewer than ``MIN_POINTS`` valid
points give all zeros.
"""

from __future__ import annotations

import importlib.util

import numpy as np
from numpy.typing import NDArray

FPFH_COMPONENTS: tuple[str, ...] = ("theta", "alpha", "phi")
FPFH_BINS = 11
FPFH_LENGTH = len(FPFH_COMPONENTS) * FPFH_BINS
FPFH_RADIUS_M = 0.02
FPFH_MAX_NN = 50
MIN_POINTS = 3


def fpfh_available() -> bool:
    """Whether open3d, the optional dependency this descriptor needs (``pip install '.[fpfh]'``), is installed."""
    return importlib.util.find_spec("open3d") is not None


def fpfh(
    points_m: NDArray[np.floating], normals: NDArray[np.floating], valid: NDArray[np.bool_] | None = None
) -> NDArray[np.float64]:
    """Aggregated FPFH histograms (n, 33) of n point sets: points and unit normals (n, S, 3), metres."""
    p = np.asarray(points_m, dtype=np.float64)
    nrm = np.asarray(normals, dtype=np.float64)
    if p.shape != nrm.shape or p.ndim != 3 or p.shape[-1] != 3:
        raise ValueError(f"points {p.shape} and normals {nrm.shape} must both be (n, S, 3)")
    finite = np.isfinite(p).all(axis=-1) & np.isfinite(nrm).all(axis=-1)
    use = finite if valid is None else (np.asarray(valid, dtype=bool) & finite)
    out = np.zeros((p.shape[0], FPFH_LENGTH))
    # Imported here, not at the top: only the thesis-fpfh-v1 feature set calls this, and open3d (with the dash and
    # Flask it pulls in) is the largest import of the service and an optional dependency (the fpfh extra).
    import open3d as o3d

    search = o3d.geometry.KDTreeSearchParamHybrid(radius=FPFH_RADIUS_M, max_nn=FPFH_MAX_NN)
    for i in range(p.shape[0]):
        if use[i].sum() < MIN_POINTS:
            continue
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p[i][use[i]]))
        cloud.normals = o3d.utility.Vector3dVector(nrm[i][use[i]])
        per_point = np.asarray(o3d.pipelines.registration.compute_fpfh_feature(cloud, search).data)
        total = per_point.sum()
        if total > 0:
            out[i] = per_point.sum(axis=1) / total
    return out
