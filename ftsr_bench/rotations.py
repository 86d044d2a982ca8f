"""Batched quaternion helpers, (w, x, y, z), body -> world."""
from __future__ import annotations

import numpy as np


def quat_rotate(q, v):
    """Rotate v (N, 3) from body to world by q (N, 4)."""
    w, u = q[:, :1], q[:, 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_rotate_inverse(q, v):
    """Rotate v (N, 3) from world to body by q (N, 4)."""
    w, u = q[:, :1], -q[:, 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_mul(a, b):
    aw, ax, ay, az = a.T
    bw, bx, by, bz = b.T
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], -1)


def quat_from_euler(roll, pitch, yaw):
    """Intrinsic z-y-x (yaw, pitch, roll) Euler angles -> quaternion, arrays (N,)."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.stack([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy], -1)


def yaw_of(q):
    w, x, y, z = q.T
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def body_z_axis(q):
    """World-frame body z axis (N, 3)."""
    w, x, y, z = q.T
    return np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], -1)


def tilt_of(q):
    """Angle (N,) between the body z axis and world z, rad: 0 upright, pi/2 lying on a side."""
    return np.arccos(np.clip(body_z_axis(q)[:, 2], -1, 1))


def body_y_axis(q):
    w, x, y, z = q.T
    return np.stack([2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)], -1)


def projected_gravity(q):
    """Unit gravity direction in the body frame (0, 0, -1 when upright)."""
    g = np.zeros((len(q), 3))
    g[:, 2] = -1.0
    return quat_rotate_inverse(q, g)
