"""Cross-backend consistency checks: the same URDF, PD law and forces give the same physics in
MuJoCo and PyBullet within stated tolerances. Each check reports the measured gap, its
tolerance and why the tolerance is what it is."""
from __future__ import annotations

import numpy as np

import backends
import robots

from .force import upright_rotation_vector
from .rotations import quat_from_euler, tilt_of

G = 9.81
# attitude hold for the rolling and standing checks: stiffer than the inverted-pendulum
# gravity torque m g l ~ 170 N m/rad of the wheeled biped, applied at policy rate
HOLD_KP, HOLD_KD = 600.0, 60.0


def _pair(spec, n=1):
    return {"mujoco": backends.make("mujoco", spec, "flat", n),
            "pybullet": backends.make("pybullet", spec, "flat", n, num_workers=1)}


def _check(name, measured, gap, tol, why):
    return {"name": name, "measured": measured, "gap": float(gap), "tolerance": float(tol),
            "passed": bool(gap <= tol), "why": why}


def _hold(spec, n=1):
    return np.tile(spec.arr("default_joint_pos"), (n, 1)), np.zeros((n, len(spec.wheel_joints)))


def check_model(spec, bes):
    da, db = bes["mujoco"].describe(), bes["pybullet"].describe()
    out = []
    mass_gap = max(abs(da["link_mass"][k] - db["link_mass"].get(k, np.inf)) for k in da["link_mass"])
    out.append(_check("link masses", {"mujoco_total": da["total_mass"], "pybullet_total": db["total_mass"]},
                      mass_gap, 1e-9, "both read the URDF's <mass> values"))
    inertia_gap = max(np.max(np.abs(np.subtract(da["link_inertia"][k], db["link_inertia"][k])) /
                             np.maximum(np.abs(da["link_inertia"][k]), 1e-9))
                      for k in da["link_inertia"] if k in db["link_inertia"])
    out.append(_check("principal inertias (relative)", None, inertia_gap, 1e-4,
                      "both diagonalize the URDF inertia tensors"))
    lim_gap = 0.0
    for j, a in da["joint_limits"].items():
        b = db["joint_limits"].get(j)
        if (a is None) != (b is None):
            lim_gap = np.inf
        elif a is not None:
            lim_gap = max(lim_gap, np.max(np.abs(np.subtract(a, b))))
    out.append(_check("joint limits", None, lim_gap, 1e-9, "both read the URDF's <limit> elements"))
    return out


def check_free_fall(spec, bes):
    res = {}
    for name, be in bes.items():
        be.reset([0], np.array([[0, 0, 3.0]]), np.array([[1.0, 0, 0, 0]]), np.array([spec.default_joint_pos]))
        q, w = _hold(spec)
        for _ in range(15):   # 0.3 s
            be.step(q, w)
        st = be.state()
        res[name] = (float(st.base_pos[0, 2]), float(st.base_lin_vel[0, 2]))
    t = 0.3
    analytic = (3.0 - 0.5 * G * t * t, -G * t)
    gap = max(abs(res[k][1] - analytic[1]) for k in res)
    return [_check("free fall: vertical velocity after 0.3 s (m/s)", {**res, "analytic": analytic}, gap, 0.02,
                   "both integrate gravity exactly up to the time step (semi-implicit Euler, 5 ms)")]


def check_hover(spec, bes):
    res = {}
    for name, be in bes.items():
        be.reset([0], np.array([[0, 0, 2.0]]), np.array([[1.0, 0, 0, 0]]), np.array([spec.default_joint_pos]))
        q, w = _hold(spec)
        f = np.array([[0, 0, be.total_mass * G]])
        for _ in range(50):
            be.step(q, w, (f, np.zeros((1, 3))))
        st = be.state()
        res[name] = float(st.base_lin_vel[0, 2])
    gap = max(abs(v) for v in res.values())
    return [_check("hover at m g: vertical velocity after 1 s (m/s)", res, gap, 0.02,
                   "the net external force is zero; only PD-held joints move the base relative to the CoM")]


def check_settle(spec, bes):
    res = {}
    quat = quat_from_euler(np.zeros(1), np.array([-np.pi / 2]), np.zeros(1))
    for name, be in bes.items():
        be.reset([0], np.array([[0, 0, spec.lying_height_max + 0.05]]), quat, np.array([spec.default_joint_pos]))
        q, w = _hold(spec)
        for _ in range(100):   # 2 s
            be.step(q, w)
        st = be.state()
        tilt = float(tilt_of(st.base_quat)[0])
        res[name] = {"height": float(st.base_pos[0, 2]), "tilt": tilt, "trunk_contact": bool(st.trunk_contact[0])}
    hgap = abs(res["mujoco"]["height"] - res["pybullet"]["height"])
    tgap = abs(res["mujoco"]["tilt"] - res["pybullet"]["tilt"])
    return [_check("passive settle from the same supine state: base height gap (m)", res, hgap, 0.03,
                   "soft (MuJoCo) vs hard (Bullet) contacts: MuJoCo rests a few mm inside the ground"),
            _check("passive settle: torso tilt gap (rad)", None, tgap, 0.1,
                   "the resting pose depends on friction and contact models; same within ~5 deg")]


def drop_rebound(be, spec, restitution, drop=0.55):
    """Drops the supine robot (joints held) from `drop` m above its rest height, one env per
    restitution value; -> (height regained after the first touchdown's lowest point, height
    range over the second second), metres."""
    e = np.asarray(restitution, dtype=float)
    n = len(e)
    quat = quat_from_euler(np.zeros(n), np.full(n, -np.pi / 2), np.zeros(n))
    pos = np.zeros((n, 3))
    pos[:, 2] = 0.05 + drop
    be.randomize(np.arange(n), {"restitution": e})
    be.reset(np.arange(n), pos, quat, np.tile(spec.arr("default_joint_pos"), (n, 1)))
    q, w = _hold(spec, n)
    z = []
    for _ in range(100):   # 2 s
        be.step(q, w)
        z.append(be.state().base_pos[:, 2].copy())
    z = np.array(z)
    rebound = np.zeros(n)
    for i in range(n):
        first = int(np.argmax(z[:, i] < 0.15))          # first touchdown (supine rest: ~0.05 m)
        trough = first + int(np.argmin(z[first:first + 10, i]))
        rebound[i] = z[trough:, i].max() - z[trough, i]
    return rebound, z[50:].max(0) - z[50:].min(0)


def check_bounce(spec, bes):
    res = {}
    for name, be in bes.items():   # one env each: one drop per value
        res[name] = np.concatenate([drop_rebound(be, spec, [e])[0] for e in (0.15, 0.5)])
        be.randomize([0], {"restitution": np.zeros(1)})   # back to both backends' default
    gaps = np.abs(res["mujoco"] - res["pybullet"])
    meas = {name: {"rebound_m": r.round(3).tolist()} for name, r in res.items()}
    return [_check("drop from 0.55 m, contact restitution 0.15: rebound gap (m)", meas, gaps[0], 0.03,
                   "the lowest contact value of the paper's rule (e / 2): both regain only a few cm"),
            _check("drop from 0.55 m, contact restitution 0.5: rebound gap (m)", None, gaps[1], 0.12,
                   "PyBullet applies e as a coefficient of restitution, MuJoCo's soft contact only "
                   "lowers its damping ratio (no rebound velocity): PyBullet bounces higher")]


def check_pd_step(spec, bes):
    """Hovering at m g, a step of +0.4 rad on the first leg pitch joint; compare trajectories."""
    j = 1 if spec.name == "wheeled_biped" else spec.joint_names.index("left_knee_joint")
    traj = {}
    for name, be in bes.items():
        be.reset([0], np.array([[0, 0, 2.0]]), np.array([[1.0, 0, 0, 0]]), np.array([spec.default_joint_pos]))
        q, w = _hold(spec)
        q = q.copy()
        q[0, j] += 0.4
        f = np.array([[0, 0, be.total_mass * G]])
        out = []
        for _ in range(25):   # 0.5 s
            be.step(q, w, (f, np.zeros((1, 3))))
            out.append(be.state().joint_pos[0, j])
        traj[name] = np.array(out)
    gap = float(np.max(np.abs(traj["mujoco"] - traj["pybullet"])))
    final = {k: float(v[-1]) for k, v in traj.items()}
    return [_check(f"PD step response of {spec.joint_names[j]}: max trajectory gap (rad)", final, gap, 0.08,
                   "PyBullet has no joint armature (MuJoCo adds the spec's reflected rotor inertia), so the "
                   "transient differs slightly; the steady state agrees")]


def _upright_hold(be, spec, steps, wheel_v=0.0, support=0.0):
    q, w = _hold(spec)
    w = w + wheel_v
    xs = []
    for _ in range(steps):
        for _ in range(4):   # the hold acts on the 0.15 kg m^2 torso: update it at physics rate
            st = be.state()
            tq = HOLD_KP * upright_rotation_vector(st.base_quat) - HOLD_KD * st.base_ang_vel
            tq[:, 2] = 0.0
            be.step(q, w, (np.array([[0, 0, support]]), tq), substeps=1)
        xs.append(be.state())
    return xs


def check_wheels(spec, bes):
    if not spec.wheel_joints:
        return []
    omega = 5.0
    res = {}
    for name, be in bes.items():
        be.reset([0], np.array([[0, 0, spec.nominal_height + 0.005]]), np.array([[1.0, 0, 0, 0]]),
                 np.array([spec.default_joint_pos]))
        sts = _upright_hold(be, spec, 100, wheel_v=omega, support=0.8 * be.total_mass * G)
        # wheel-centre speed over the last 0.5 s (rolling without slip: v = r * omega_abs)
        v = (sts[-1].foot_pos[0, 0, 0] - sts[-26].foot_pos[0, 0, 0]) / (25 * 0.02)
        # absolute wheel spin about y: base pitch rate + the leg pitch joints + the wheel joint
        # (the joint speed alone is relative to the tibia, which sways as the legs sag)
        pitch = [i for i, j in enumerate(spec.joint_names) if ("femur" in j or "tibia" in j) and j.startswith("left")]
        wheel = np.mean([s.base_ang_vel[0, 1] + s.joint_vel[0, pitch].sum() + s.joint_vel[0, spec.wheel_idx[0]]
                         for s in sts[-25:]])
        res[name] = {"wheel_centre_vx": float(v), "wheel_speed": float(wheel), "r_omega": float(spec.wheel_radius * wheel)}
    gap = max(abs(r["wheel_centre_vx"] - r["r_omega"]) / max(abs(r["r_omega"]), 1e-6) for r in res.values())
    return [_check("wheels at 5 rad/s: wheel-centre speed vs r * omega (relative)", res, gap, 0.1,
                   "rolling without slip (0.8 m g carried by a support force, 0.2 m g by the wheels); "
                   "friction-model creep and leg sway stay within 10 %")]


def check_contact_force(spec, bes):
    res = {}
    for name, be in bes.items():
        be.reset([0], np.array([[0, 0, spec.nominal_height + 0.005]]), np.array([[1.0, 0, 0, 0]]),
                 np.array([spec.default_joint_pos]))
        mg = be.total_mass * G
        sts = _upright_hold(be, spec, 100, support=0.5 * mg)
        fz = np.mean([s.contact_forces[0, :, 2].sum() for s in sts[-25:]])
        res[name] = {"feet_force_z": float(fz), "expected": float(0.5 * mg)}
    gap = max(abs(r["feet_force_z"] - r["expected"]) / r["expected"] for r in res.values())
    return [_check("contact force at rest: wheels/feet carry m g - support (relative)", res, gap, 0.05,
                   "static equilibrium with half the weight carried by a vertical support force; the "
                   "attitude-hold torque is a pure moment and adds no vertical force")]


def run_checks(robot: str) -> dict:
    spec = robots.get(robot)
    bes = _pair(spec)
    try:
        checks = []
        for fn in (check_model, check_free_fall, check_hover, check_settle, check_pd_step, check_wheels,
                   check_contact_force, check_bounce):
            checks += fn(spec, bes)
    finally:
        for be in bes.values():
            be.close()
    return {"robot": robot, "checks": checks, "passed": all(c["passed"] for c in checks)}


def format_report(res: dict) -> str:
    lines = [f"consistency  robot={res['robot']}  (MuJoCo vs PyBullet)",
             f"{'check':62s}{'gap':>10s}{'tol':>9s}  result"]
    for c in res["checks"]:
        lines.append(f"{c['name'][:62]:62s}{c['gap']:10.4f}{c['tolerance']:9.3f}  {'ok' if c['passed'] else 'FAIL'}")
    lines.append("all passed" if res["passed"] else "SOME CHECKS FAILED")
    if "pybullet" not in robots.TASK_BACKENDS.get(res["robot"], ("pybullet",)):
        lines.append(f"{res['robot']} is MuJoCo-only (robots.TASK_BACKENDS): PyBullet has no joint armature, "
                     "and explicit PD at 200 Hz shakes its light links there; the task refuses it in PyBullet")
    return "\n".join(lines)
