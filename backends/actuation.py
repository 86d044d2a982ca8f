"""The one actuation function both backends call on every physics substep (numpy).

    legs:   tau* = kp (q* - q) - kd qdot                 (explicit PD)
    wheels: tau* = kd_w (v* - qdot)                      (velocity control)
    motor:  tau  = clip(strength * tau*, -L(qdot), L(qdot))

The motor model is a linear torque-speed curve: while the motor drives the joint (tau and
qdot of the same sign) the available torque falls linearly from the effort limit at rest to
zero at the velocity limit, L = effort * clip(1 - |qdot| / v_max, 0, 1). Braking (tau against
qdot) is limited by the effort limit only, as in a real motor driver. `strength` is the
domain-randomized motor strength (1 by default).
"""
from __future__ import annotations

import numpy as np


def pd_torque(q_target, v_target, q, qdot, kp, kd, wheel_mask):
    """Desired torque (N m) before the motor model; arrays (N, J), gains (N, J) or (J,)."""
    leg = kp * (q_target - q) - kd * qdot
    wheel = kd * (v_target - qdot)
    return np.where(wheel_mask, wheel, leg)


def motor_limit(tau, qdot, effort, v_max):
    """Clip tau (N, J) along the torque-speed line of each motor."""
    motoring = tau * qdot > 0
    speed_room = np.clip(1.0 - np.abs(qdot) / v_max, 0.0, 1.0)
    limit = np.where(motoring, effort * speed_room, effort)
    return np.clip(tau, -limit, limit)


def actuate(q_target, v_target, q, qdot, kp, kd, wheel_mask, effort, v_max, strength=1.0):
    """PD (or wheel velocity) law followed by the motor model: the applied joint torques."""
    tau = strength * pd_torque(q_target, v_target, q, qdot, kp, kd, wheel_mask)
    return motor_limit(tau, qdot, effort, v_max)
