"""Path parameter s and the small rotation maths the plan needs (pure numpy, no Pinocchio objects).

s is the arc length of the end-effector reference path with rotations counted through a
characteristic length L (docs/method.md §4): ``ds = sqrt(|dp|^2 + (L |dphi|)^2)``, so a pure
rotation of the tool advances s as well.

Quaternions are ``(x, y, z, w)`` (Pinocchio/Eigen coefficient order), unit norm. Functions here take
and return plain arrays so that the controller's hot path creates no ``pinocchio.SE3`` objects.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "distance_to_polyline",
    "path_increment",
    "quat_from_matrix",
    "quat_slerp",
    "matrix_from_quat",
]


def path_increment(dp: np.ndarray, dphi: np.ndarray, characteristic_length_m: float) -> float:
    """Path-parameter increment ``sqrt(|dp|^2 + (L |dphi|)^2)`` [m].

    Args:
        dp: (3,) position increment [m].
        dphi: (3,) rotation-vector increment [rad].
        characteristic_length_m: L [m], the length one radian of tool rotation counts for.
    """
    p2 = float(dp[0] * dp[0] + dp[1] * dp[1] + dp[2] * dp[2])
    r2 = float(dphi[0] * dphi[0] + dphi[1] * dphi[1] + dphi[2] * dphi[2])
    return math.sqrt(p2 + characteristic_length_m * characteristic_length_m * r2)


def quat_from_matrix(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(x, y, z, w)`` of a 3 x 3 rotation matrix, ``w >= 0`` (Shepperd's method)."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = np.asarray(rotation, dtype=float).tolist()
    trace = m00 + m11 + m22
    if trace > 0.0:
        k = 0.5 / math.sqrt(trace + 1.0)
        q = (k * (m21 - m12), k * (m02 - m20), k * (m10 - m01), 0.25 / k)
    elif m00 >= m11 and m00 >= m22:
        k = 0.5 / math.sqrt(1.0 + m00 - m11 - m22)
        q = (0.25 / k, k * (m01 + m10), k * (m02 + m20), k * (m21 - m12))
    elif m11 >= m22:
        k = 0.5 / math.sqrt(1.0 + m11 - m00 - m22)
        q = (k * (m01 + m10), 0.25 / k, k * (m12 + m21), k * (m02 - m20))
    else:
        k = 0.5 / math.sqrt(1.0 + m22 - m00 - m11)
        q = (k * (m02 + m20), k * (m12 + m21), 0.25 / k, k * (m10 - m01))
    x, y, z, w = q
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if w < 0.0:
        norm = -norm
    return np.array((x / norm, y / norm, z / norm, w / norm))


def matrix_from_quat(quat: np.ndarray) -> np.ndarray:
    """3 x 3 rotation matrix of a quaternion ``(x, y, z, w)`` (normalised first)."""
    x, y, z, w = np.asarray(quat, dtype=float).tolist()
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)],
            [2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)],
            [2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)],
        ]
    )


def quat_slerp(q0: np.ndarray, q1: np.ndarray, alpha: float) -> np.ndarray:
    """Spherical linear interpolation, exact at ``alpha = 0`` and ``alpha = 1`` (shortest arc).

    Args:
        q0: (4,) start quaternion ``(x, y, z, w)``.
        q1: (4,) end quaternion.
        alpha: Fraction in [0, 1].
    """
    dot = float(q0 @ q1)
    sign = 1.0
    if dot < 0.0:
        dot, sign = -dot, -1.0
    if dot > 0.9995:  # nearly equal: normalised lerp is exact to rounding here
        out = (1.0 - alpha) * q0 + (sign * alpha) * q1
        return out / math.sqrt(float(out @ out))
    theta = math.acos(min(dot, 1.0))
    sin_theta = math.sin(theta)
    w0 = math.sin((1.0 - alpha) * theta) / sin_theta
    w1 = sign * math.sin(alpha * theta) / sin_theta
    return w0 * q0 + w1 * q1


def distance_to_polyline(points: np.ndarray, vertices: np.ndarray, chunk: int = 256) -> np.ndarray:
    """Distance of each point to a polyline (the contour error of a path) [m].

    Brute force over all segments, chunked: an analysis tool, not for the control loop.

    Args:
        points: (N, 3) points [m].
        vertices: (M, 3) polyline vertices in order [m], M >= 1.
        chunk: Points processed per vectorised block.

    Returns:
        (N,) distances [m].
    """
    pts = np.asarray(points, dtype=float).reshape(-1, vertices.shape[1])
    verts = np.asarray(vertices, dtype=float)
    if verts.shape[0] == 1:
        return np.linalg.norm(pts - verts[0], axis=1)
    a = verts[:-1]
    d = verts[1:] - a
    dd = np.einsum("ij,ij->i", d, d)
    dd_safe = np.where(dd > 0.0, dd, 1.0)
    out = np.empty(pts.shape[0])
    for start in range(0, pts.shape[0], chunk):
        block = pts[start : start + chunk]
        r = block[:, None, :] - a[None, :, :]
        alpha = np.clip(np.einsum("nmj,mj->nm", r, d) / dd_safe, 0.0, 1.0)
        alpha = np.where(dd > 0.0, alpha, 0.0)
        e = r - alpha[:, :, None] * d[None, :, :]
        out[start : start + chunk] = np.sqrt(np.min(np.einsum("nmj,nmj->nm", e, e), axis=1))
    return out
