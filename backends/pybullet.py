"""PyBullet backend: the same URDF and heightfield, torque control with the shared actuation
function on every substep (default motors disabled), the wrench re-applied every substep
(PyBullet clears external forces after each stepSimulation), environments spread over
worker processes so all cores are used: each worker holds DIRECT clients (worlds) of up to
ROBOTS_PER_WORLD robots each with their ground, robots colliding with the ground only (collision
filter groups), so one stepSimulation steps a world's robots together. A worker runs all the
substeps of one world, then the next (its data stays in the CPU cache for the four).

Conventions converted at this module's boundary only:
- quaternions: PyBullet (x, y, z, w) <-> project (w, x, y, z);
- PyBullet's base pose/velocity is that of the base's inertial (CoM) frame; the project's
  is the base link frame (as MuJoCo's free joint), so poses and velocities are shifted;
- angular velocity: PyBullet's world frame -> body frame.

Worlds of up to ROBOTS_PER_WORLD robots, several per worker: one client per environment kept
the CPU caches cold and every API call paid for it (~128 clients per worker: backend 69 vs 60 us
per robot-substep), while one world per worker slowed about quadratically with its robots
(PyBullet's step and its contact query both scan the whole world: a raw substep cost 45 / 55 /
90 / 190 us per robot at 128 / 256 / 512 / 1,024 robots in one world). Many envs share a tile (training: env i
on tile i mod num_tiles; evaluation: four per tile), so each robot lives in its own slot of the
world: robot k and its own copy of its tile's heightfield (plus a margin) are shifted by a
world offset, which the state read-out removes again -- heights match the numpy array
exactly, and robots never overlap (they would cost the broadphase dearly even with the
collision filter that keeps them from touching each other). Rendering uses a separate client
with one visual copy of the robot, so the physics world is never touched.

Workers are their own programs (`python -c "from backends.pybullet import serve; serve()"`),
not multiprocessing children: a spawned child re-runs the caller's main module, which breaks a
plain script without a main guard, a script on stdin, and `python -c`. A worker reads its
orders from a socket, writes its C library's chatter nowhere, keeps its stderr in a temporary
file that the parent quotes if the worker dies, and ends when its parent does (`lifeline`).
Not supported by PyBullet's API: changing the base CoM at run time (`base_com_offset` is
ignored, and reported in `unsupported_randomization`) and joint armature.

Why one module of ~700 lines: it is the whole boundary to one engine (its worlds, robots, the
worker program and the parent's handle on it), and every frame conversion above has to stay in
one place.
"""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
from multiprocessing.connection import Connection

import numpy as np

from .actuation import actuate
from .base import PHYSICS_DT, Actuators, RobotState, check_params, check_reset_args, check_step_args

CONTACT_GROUND = -1
TILE_MARGIN = 1.0  # m of heightfield loaded around each env's tile
SLOT_GAP = 2.0     # m of void between neighbouring robots' ground patches
# collision filter: robots (group ROBOT) collide with the ground (group GROUND) only
GROUND_GROUP, ROBOT_GROUP = 1, 2
GRAVITY = 9.81     # m/s^2, the worlds' gravity
# robots per PyBullet world; a worker steps its worlds one after another, each through all its
# substeps. Measured (backend step + state per env, 256 / 1,024 envs on 2 cores): 57 / 65 us at 16
# a world, 59 / 66 us at 32, 64 / 73 us at 64
ROBOTS_PER_WORLD = 32


# -- quaternion helpers (w, x, y, z) -------------------------------------------------------
def _cross(a, b):
    """a x b over the last axis; np.cross costs ~16 us a call on small arrays, this ~3 us."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], -1)


def _rot(q, v):
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * _cross(u, v)
    return v + w * t + _cross(u, t)


def _rot_inv(q, v):
    return _rot(np.concatenate([q[..., :1], -q[..., 1:]], -1), v)


def _to_pb(q):
    return [float(q[1]), float(q[2]), float(q[3]), float(q[0])]


def _joint_array(reads):
    """(n, J, 2) positions and velocities from per-robot getJointStates results."""
    return np.array([[(js[0], js[1]) for js in r] for r in reads], dtype=float)


def _batch_state(robots, joints, torque):
    """The RobotState fields of these robots as (n, ...) arrays, in the project's conventions:
    base link frame (PyBullet reports the inertial frame), (w, x, y, z) quaternions, body-frame
    angular velocity. `joints`: their (n, J, 2) joint read-out, taken after the last substep;
    `torque`: (n, J) the torques applied on it."""
    rows = [w.raw_state() for w in robots]
    n, nf = len(rows), len(robots[0].foot_links)
    col = lambda k: np.array([r[k] for r in rows], dtype=float)  # noqa: E731
    off = np.array([w.offset for w in robots])    # world -> terrain coordinates
    com, qpb, v_com, ang_w = col(0) - off, col(1), col(2), col(3)
    quat = qpb[:, [3, 0, 1, 2]]
    com_local = np.array([w.com_local for w in robots])
    pos = com - _rot(quat, com_local)
    lin = v_com + _cross(ang_w, pos - com)
    ang_body = _rot_inv(quat, ang_w)
    feet = col(4).reshape(n, nf, 3)
    trunk = np.array([r[5] for r in rows], dtype=bool)
    foot_pos = col(6).reshape(n, nf, 3) - off[:, None, :]
    return [pos, quat, lin, ang_body, joints[..., 0].copy(), joints[..., 1].copy(), torque.copy(), feet,
            trunk, foot_pos]


def _load_ground(c, pb, ground, offset=(0.0, 0.0)):
    """A static ground body: a plane for flat ground, else a heightfield patch (heights,
    origin in terrain coordinates, resolution) shifted by `offset` (m, x and y)."""
    heights, origin, res = ground
    if heights is None:
        shape = c.createCollisionShape(pb.GEOM_PLANE)
        body = c.createMultiBody(0, shape, basePosition=[0, 0, 0])
    else:
        nx, ny = heights.shape
        lo, hi = float(heights.min()), float(heights.max())
        data = heights.T.ravel()  # index ix + iy * nx: rows run along x
        shape = c.createCollisionShape(pb.GEOM_HEIGHTFIELD, meshScale=[res, res, 1.0],
                                       heightfieldData=data.tolist(), numHeightfieldRows=nx,
                                       numHeightfieldColumns=ny)
        centre = [origin[0] + offset[0] + (nx - 1) * res / 2, origin[1] + offset[1] + (ny - 1) * res / 2,
                  (lo + hi) / 2]
        body = c.createMultiBody(0, shape, basePosition=centre)
    c.changeDynamics(body, -1, lateralFriction=1.0, restitution=1.0)
    c.setCollisionFilterGroupMask(body, -1, GROUND_GROUP, ROBOT_GROUP)
    return body


def _pybullet():
    """The pybullet module, imported without the "pybullet build time: ..." line its C code
    prints on stderr in every process that imports it (the main one and each worker)."""
    from .quiet import c_stderr_silenced
    with c_stderr_silenced():
        import pybullet
    return pybullet


def _client(pb):
    from pybullet_utils import bullet_client
    c = bullet_client.BulletClient(connection_mode=pb.DIRECT)
    c.setGravity(0, 0, -GRAVITY)
    c.setTimeStep(PHYSICS_DT)
    c.setPhysicsEngineParameter(numSubSteps=0, numSolverIterations=50, enableConeFriction=1)
    return c


class _Sim:
    """A worker's world: one DIRECT client; robots and their ground patches are added by
    `_Robot` (flat ground: one plane shared by all)."""

    def __init__(self, spec, flat: bool):
        pb = _pybullet()
        self.pb, self.spec = pb, spec
        c = self.c = _client(pb)
        self.plane = _load_ground(c, pb, (None, None, 0.0)) if flat else None   # shared by all robots
        import functools
        self.step = functools.partial(pb.stepSimulation, physicsClientId=c._client)
        self._view = None   # [client, robot copy, its ground body, robot shown] for rendering

    def save(self):
        return self.c.saveState()

    def restore(self, sid):
        self.c.restoreState(sid)

    def render(self, robot, width, height, camera):
        """Image of one robot: its pose copied onto a visual copy in a render client that holds
        that robot's ground only."""
        pb = self.pb
        if self._view is None:
            c = _client(pb)
            self._view = [c, _Robot(self, self.spec, (None, None, 0.0), (0.0, 0.0), (0.0, 0.0), client=c),
                          None, None]
        c, view, ground, shown = self._view
        if shown is not robot:
            if ground is not None:
                c.removeBody(ground)
            self._view[2:] = [_load_ground(c, pb, robot.ground_patch, robot.offset), robot]
        com, qpb = robot._base()
        c.resetBasePositionAndOrientation(view.robot, com, qpb)
        for j, js in zip(view.jidx, robot._get_js()):
            c.resetJointState(view.robot, j, js[0], 0.0)
        cam = camera or {}
        m = c.computeViewMatrixFromYawPitchRoll(
            cameraTargetPosition=[com[0], com[1], max(com[2], 0.3)], distance=cam.get("distance", 2.6),
            yaw=cam.get("azimuth", 120.0) - 90.0, pitch=cam.get("elevation", -18.0), roll=0, upAxisIndex=2)
        proj = c.computeProjectionMatrixFOV(fov=45, aspect=width / height, nearVal=0.05, farVal=50)
        img = c.getCameraImage(width, height, m, proj, renderer=pb.ER_TINY_RENDERER)
        return np.reshape(np.asarray(img[2], dtype=np.uint8), (height, width, 4))[:, :, :3].copy()

    def close(self):
        self.c.disconnect()
        if self._view is not None:
            self._view[0].disconnect()


class _Robot:
    """One environment's robot in a worker's world (or in the render client)."""

    def __init__(self, sim, spec, ground_patch, offset, tile_xy, client=None):
        """ground_patch: (heights, origin, resolution) of its tile, heights None on flat ground
        (the world's plane); offset: (x, y) m from terrain to world coordinates (its slot);
        client: a render client to load a visual copy into (no ground of its own)."""
        pb = self.pb = sim.pb
        self.sim = sim   # its world (rendering goes through it)
        c = self.c = client or sim.c
        self.ground_patch = ground_patch
        self.offset = np.array([offset[0], offset[1], 0.0])
        if client is not None:
            self.ground = None
        elif ground_patch[0] is None:
            self.ground = sim.plane
        else:
            self.ground = _load_ground(c, pb, ground_patch, offset)
        self.robot = c.loadURDF(spec.urdf_path, basePosition=[tile_xy[0] + offset[0], tile_xy[1] + offset[1], 1.0],
                                flags=pb.URDF_USE_INERTIA_FROM_FILE)
        r = self.robot
        names = {c.getJointInfo(r, i)[1].decode(): i for i in range(c.getNumJoints(r))}
        links = {c.getJointInfo(r, i)[12].decode(): i for i in range(c.getNumJoints(r))}
        links[c.getBodyInfo(r)[0].decode()] = -1
        missing = [j for j in spec.joint_names if j not in names]
        if missing:
            raise ValueError(f"joints {missing} not found in {spec.urdf_path}")
        self.jidx = [names[j] for j in spec.joint_names]
        self.foot_links = [links[l] for l in spec.foot_links]
        self.trunk_links = {links[l] for l in spec.trunk_links if l in links}
        c.setJointMotorControlArray(r, self.jidx, pb.VELOCITY_CONTROL, forces=[0.0] * len(self.jidx))
        for j, d in zip(self.jidx, spec.damping):
            c.changeDynamics(r, j, jointDamping=d, linearDamping=0.0, angularDamping=0.0)
        c.changeDynamics(r, -1, linearDamping=0.0, angularDamping=0.0)
        self.all_links = [-1] + list(range(c.getNumJoints(r)))
        for l in self.all_links:
            c.changeDynamics(r, l, lateralFriction=1.0, restitution=0.0)
            c.setCollisionFilterGroupMask(r, l, ROBOT_GROUP, GROUND_GROUP)
        self.base_mass0 = c.getDynamicsInfo(r, -1)[0]
        self.com_local = np.array(c.getDynamicsInfo(r, -1)[3])  # base inertial frame in link frame
        self.total_mass = sum(c.getDynamicsInfo(r, l)[0] for l in self.all_links)
        # the hot path calls the module functions with physicsClientId directly: the
        # bullet_client wrapper adds ~40 % to each call
        cid = self._cid = c._client
        self.foot_index = {l: k for k, l in enumerate(self.foot_links)}
        import functools
        self._get_js = functools.partial(pb.getJointStates, r, self.jidx, physicsClientId=cid)
        self._set_tau = functools.partial(pb.setJointMotorControlArray, r, self.jidx, pb.TORQUE_CONTROL,
                                          physicsClientId=cid)
        self._base = functools.partial(pb.getBasePositionAndOrientation, r, physicsClientId=cid)
        self._force = functools.partial(pb.applyExternalForce, r, -1, physicsClientId=cid)
        self._torque = functools.partial(pb.applyExternalTorque, r, -1, physicsClientId=cid)

    # link frame <-> inertial frame
    def reset(self, pos, quat, qj, lin=None, ang_body=None, qdj=None):
        c = self.c
        com = pos + _rot(quat, self.com_local)
        c.resetBasePositionAndOrientation(self.robot, (com + self.offset).tolist(), _to_pb(quat))
        lin = np.zeros(3) if lin is None else lin
        ang_w = _rot(quat, np.zeros(3) if ang_body is None else ang_body)
        v_com = lin + _cross(ang_w, com - pos)
        c.resetBaseVelocity(self.robot, v_com.tolist(), ang_w.tolist())
        qdj = np.zeros(len(self.jidx)) if qdj is None else qdj
        for j, q, qd in zip(self.jidx, qj, qdj):
            c.resetJointState(self.robot, j, float(q), float(qd))

    def push(self, force, torque):
        """The base wrench, at the CoM, world frame (PyBullet clears external forces after every
        stepSimulation, so this is re-applied on every substep)."""
        com, _ = self._base()
        self._force(force, com, self.pb.WORLD_FRAME)
        self._torque(torque, self.pb.WORLD_FRAME)

    def raw_state(self):
        """This robot's engine read-out as plain Python values (no numpy: ~10 tiny-array calls
        per robot cost more than its physics step); `_batch_state` converts the frames."""
        pb, cid, r = self.pb, self._cid, self.robot
        com, qpb = pb.getBasePositionAndOrientation(r, physicsClientId=cid)
        v_com, ang_w = pb.getBaseVelocity(r, physicsClientId=cid)
        nf = len(self.foot_links)
        feet = [0.0] * (3 * nf)
        trunk = False
        for cp in pb.getContactPoints(bodyA=r, bodyB=self.ground, physicsClientId=cid):
            link = cp[3]
            if link in self.trunk_links:
                trunk = True
            k = self.foot_index.get(link)
            if k is not None:
                # force of the ground (B) on the link (A): normal along contactNormalOnB plus
                # the two friction forces along their directions
                fn, n, f1, d1, f2, d2 = cp[9], cp[7], cp[10], cp[11], cp[12], cp[13]
                for a in range(3):
                    feet[3 * k + a] += fn * n[a] + f1 * d1[a] + f2 * d2[a]
        foot_pos = [ls[4] for ls in pb.getLinkStates(r, self.foot_links, physicsClientId=cid)]
        return (com, qpb, v_com, ang_w, feet, trunk, foot_pos)

    def randomize(self, p):
        c, r = self.c, self.robot
        if "friction" in p or "restitution" in p:
            kw = {}
            if "friction" in p:
                kw["lateralFriction"] = float(p["friction"])
            if "restitution" in p:
                kw["restitution"] = float(p["restitution"])
            for l in self.all_links:
                c.changeDynamics(r, l, **kw)
        if "base_mass_offset" in p:
            c.changeDynamics(r, -1, mass=float(self.base_mass0 + p["base_mass_offset"]))

    def describe(self):
        c, r = self.c, self.robot
        names = {-1: c.getBodyInfo(r)[0].decode()}
        names.update({i: c.getJointInfo(r, i)[12].decode() for i in range(c.getNumJoints(r))})
        out = {"link_mass": {}, "link_inertia": {}, "joint_limits": {}, "total_mass": self.total_mass}
        for l, name in names.items():
            info = c.getDynamicsInfo(r, l)
            if info[0] > 0:
                out["link_mass"][name] = float(info[0])
                out["link_inertia"][name] = sorted(float(x) for x in info[2])
        for j in self.jidx:
            ji = c.getJointInfo(r, j)
            lo, hi = ji[8], ji[9]
            out["joint_limits"][ji[1].decode()] = [lo, hi] if lo <= hi and ji[2] != self.pb.JOINT_FIXED and hi > lo else None
        return out


def serve():
    """A worker process's program (`PybulletBackend` starts it with `python -c`): argv holds the
    file descriptor of its socket to the parent and the parent's pid. It reads the spec, patches,
    offsets and spawn points of its robots, answers "ok" (their masses) or its error, then
    serves orders until "close" or the end of its socket."""
    from .lifeline import exit_with_parent
    fd, parent = int(sys.argv[1]), int(sys.argv[2])
    exit_with_parent(parent)
    conn = Connection(fd)
    try:
        args = conn.recv()
    except (EOFError, OSError):
        return
    _worker(conn, *args)


def _worker(conn, spec, patches, offsets, tiles, per_world):
    try:
        flat = patches[0][0] is None
        worlds = [_Sim(spec, flat) for _ in range(-(-len(patches) // per_world))]
        robots = [_Robot(worlds[k // per_world], spec, patch, off, xy)
                  for k, (patch, off, xy) in enumerate(zip(patches, offsets, tiles))]
        act = Actuators(spec, len(robots))
        conn.send(("ok", ([r.total_mass for r in robots], len(worlds))))
    except Exception as e:  # noqa: BLE001 - reported to the parent as one line
        conn.send(("error", f"{type(e).__name__}: {e}"))
        return
    n = len(robots)
    # (n, J, 2) joint positions/velocities as of now: read after each step and reused by the
    # next substep's PD law and by "state"; dropped by whatever moves the joints outside
    # `step` (reset, set_state, raw)
    joints = None
    set_tau, get_js = ([getattr(r, a) for r in robots] for a in ("_set_tau", "_get_js"))

    def read_joints():
        return _joint_array([get() for get in get_js])

    world_steps = [w.step for w in worlds]
    # each world's robots, as a slice of the worker's
    world_rows = [slice(k, min(k + per_world, n)) for k in range(0, n, per_world)]

    def step_worlds():
        for step in world_steps:
            step()

    while True:
        try:
            cmd, arg = conn.recv()
        except (EOFError, OSError):   # the parent closed its end or died: nothing left to serve
            return
        try:
            if cmd == "step":
                jt, wv, wrench, substeps = arg
                act.set_targets(jt, wv)
                if wrench is None:
                    has, wf, wt = [False] * n, None, None
                else:
                    has = (np.any(wrench[0] != 0, 1) | np.any(wrench[1] != 0, 1)).tolist()
                    wf, wt = wrench[0].tolist(), wrench[1].tolist()
                if joints is None:
                    joints = read_joints()
                # world-major: every substep of one world, then the next, so that a world's data
                # stays in the CPU cache for its four substeps (substep-major, all worlds in turn,
                # cost 30 % more per robot once a worker's worlds outgrew the L3 cache)
                for rows, step in zip(world_rows, world_steps):
                    q, a = joints[rows], (act.q_target[rows], act.v_target[rows])
                    gains = (act.kp[rows], act.kd[rows], act.wheel_mask, act.effort, act.vmax[rows],
                             act.strength[rows])
                    for _ in range(substeps):
                        tau = actuate(*a, q[..., 0], q[..., 1], *gains)
                        for i, t in zip(range(rows.start, rows.stop), tau.tolist()):
                            set_tau[i](forces=t)
                            if has[i]:   # a zero wrench needs no calls
                                robots[i].push(wf[i], wt[i])
                        step()
                        q = _joint_array([get() for get in get_js[rows]])
                    joints[rows] = q
                    act.torque[rows] = tau
                conn.send(("ok", None))
            elif cmd == "state":
                if joints is None:
                    joints = read_joints()
                conn.send(("ok", _batch_state(robots, joints, act.torque)))
            elif cmd == "reset":
                joints = None
                for i, args in arg:
                    robots[i].reset(*args)
                    act.torque[i] = 0.0
                conn.send(("ok", None))
            elif cmd == "randomize":
                ids, params = arg
                for k, i in enumerate(ids):
                    robots[i].randomize({p: v[k] for p, v in params.items()})
                act.randomize(np.asarray(ids, dtype=np.int64), params)
                conn.send(("ok", None))
            elif cmd == "raw":
                joints = None
                for _ in range(arg):
                    step_worlds()
                conn.send(("ok", None))
            elif cmd == "render":
                i, wd, ht, cam = arg
                conn.send(("ok", robots[i].sim.render(robots[i], wd, ht, cam)))
            elif cmd == "describe":
                conn.send(("ok", robots[0].describe()))
            elif cmd == "get_state":
                conn.send(("ok", ([w.save() for w in worlds], act.torque.copy())))
            elif cmd == "set_state":
                joints = None
                for w, sid in zip(worlds, arg):
                    w.restore(sid)
                conn.send(("ok", None))
            elif cmd == "close":
                for w in worlds:
                    w.close()
                conn.send(("ok", None))
                return
        except Exception as e:  # noqa: BLE001
            joints = None
            conn.send(("error", f"{type(e).__name__}: {e}"))


class WorkerDied(RuntimeError):
    """A PyBullet worker process ended without being told to; the message says how and quotes
    the last line it wrote on stderr."""


class _Worker:
    """The parent's handle on one worker process: its socket, process and stderr file."""

    CODE = "from backends.pybullet import serve; serve()"

    def __init__(self, index: int):
        self.index = index
        parent_end, child_end = socket.socketpair()
        self.stderr = tempfile.TemporaryFile()
        env = dict(os.environ)
        env.setdefault("OMP_NUM_THREADS", "1")
        # the worker imports this package from where the parent has it, installed or not
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        env["PYTHONPATH"] = os.pathsep.join([root] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-c", self.CODE, str(child_end.fileno()), str(os.getpid())],
                pass_fds=(child_end.fileno(),), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                stderr=self.stderr, env=env)
        finally:
            child_end.close()   # the child holds its end: a dead worker then reads as EOF, not a hang
        self.conn = Connection(parent_end.detach())

    def died(self) -> WorkerDied:
        """The error that says how this worker ended (it must have ended or closed its socket)."""
        try:
            rc = self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            rc = None
        if rc is None:
            how = "closed its connection"
        elif rc < 0:
            how = f"was killed by {signal.Signals(-rc).name}"
        else:
            how = f"exited with code {rc}"
        self.stderr.seek(0)
        lines = [ln.strip() for ln in self.stderr.read().decode(errors="replace").splitlines() if ln.strip()]
        return WorkerDied(f"PyBullet worker {self.index} {how}" + (f": {lines[-1]}" if lines else ""))

    def send(self, msg):
        try:
            self.conn.send(msg)
        except OSError:   # BrokenPipe, ConnectionReset: the worker is gone
            raise self.died() from None

    def recv(self):
        while not self.conn.poll(0.5):
            if self.proc.poll() is not None and not self.conn.poll(0):
                raise self.died()
        try:
            return self.conn.recv()
        except (EOFError, OSError):
            raise self.died() from None

    def close(self):
        try:
            if self.proc.poll() is None:
                self.conn.send(("close", None))
                self.conn.recv()
        except (EOFError, OSError):
            pass
        self.conn.close()
        try:
            self.proc.wait(timeout=2)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.stderr.close()


class PybulletBackend:
    name = "pybullet"

    def __init__(self, robot_spec, terrain, num_envs, seed=0, num_workers=None, env_tiles=None,
                 robots_per_world=ROBOTS_PER_WORLD):
        """env_tiles: the tile each env lives on (default: the terrain's default spawn layout):
        each robot gets a copy of that tile's heightfield patch in its slot. robots_per_world:
        the most robots one PyBullet world of a worker holds."""
        if isinstance(robots_per_world, bool) or not isinstance(robots_per_world, int) or robots_per_world < 1:
            raise ValueError(f"robots_per_world {robots_per_world!r}; valid: an integer >= 1")
        if not os.path.isfile(robot_spec.urdf_path):
            raise ValueError(f"URDF {robot_spec.urdf_path!r} does not exist")
        self.spec, self.terrain, self.num_envs = robot_spec, terrain, num_envs
        self.num_workers = max(1, min(num_workers or os.cpu_count() or 1, num_envs))
        if env_tiles is None:
            spawn, tiles = terrain.spawn_points(num_envs)
        else:
            tiles = np.asarray(env_tiles, dtype=np.int64)
            if tiles.shape != (num_envs,) or tiles.min() < 0 or tiles.max() >= terrain.num_tiles:
                raise ValueError(f"env_tiles must be {num_envs} tile indices in 0..{terrain.num_tiles - 1}")
            spawn = terrain.tile_centres()[tiles]
        self.tile_of_env = tiles
        self.split = np.array_split(np.arange(num_envs), self.num_workers)
        self.workers = []
        masses = []
        try:
            for k in range(self.num_workers):
                self.workers.append(_Worker(k))
            for w, ids in zip(self.workers, self.split):
                w.send((robot_spec, [self._patch(tiles[i]) for i in ids], self._slots(len(ids)) - spawn[ids, :2],
                        spawn[ids, :2], robots_per_world))
            self.worlds_per_worker = []
            for w in self.workers:
                status, val = w.recv()
                if status != "ok":   # the worker's own report: the URDF or the world did not load
                    raise ValueError(f"PyBullet could not load {robot_spec.urdf_path!r}: {val}")
                masses += val[0]
                self.worlds_per_worker.append(val[1])
        except BaseException:   # one worker failed or died: none is left behind
            self.close()
            raise
        self.total_mass = float(masses[0])
        self.act_torque = np.zeros((num_envs, robot_spec.num_joints))
        self.unsupported_randomization = ("base_com_offset",)

    def _patch(self, tile):
        """(heights, origin, resolution) of a tile plus TILE_MARGIN, in terrain coordinates;
        heights None on flat ground (the world's shared plane)."""
        t = self.terrain
        if t.is_flat:
            return (None, None, t.resolution)
        centre = t.tile_centres()[tile]
        half = t.tile_size / 2 + TILE_MARGIN
        i0 = max(int(np.floor((centre[0] - half - t.origin[0]) / t.resolution)), 0)
        j0 = max(int(np.floor((centre[1] - half - t.origin[1]) / t.resolution)), 0)
        nx, ny = t.heights.shape
        k = int(round(2 * half / t.resolution)) + 1
        patch = t.heights[i0:min(i0 + k, nx), j0:min(j0 + k, ny)].copy()
        return (patch, t.origin + np.array([i0, j0]) * t.resolution, t.resolution)

    def _slots(self, n):
        """(n, 2) world x, y of the slot centres of a worker's n robots: a square grid whose
        pitch keeps neighbouring ground patches SLOT_GAP apart."""
        pitch = self.terrain.tile_size + 2 * TILE_MARGIN + SLOT_GAP
        cols = int(np.ceil(np.sqrt(n)))
        k = np.arange(n)
        return np.stack([k % cols, k // cols], 1) * pitch

    def _ask(self, workers, msgs):
        """Send each worker its message, then collect the answers; a failed or dead worker
        closes them all (the backend cannot go on with part of its envs)."""
        try:
            for w, m in zip(workers, msgs):
                w.send(m)
            out = [w.recv() for w in workers]
        except WorkerDied:
            self.close()
            raise
        for status, val in out:
            if status != "ok":
                raise RuntimeError(f"PyBullet worker failed: {val}")
        return [val for _, val in out]

    def _call(self, msgs):
        return self._ask(self.workers, msgs)

    def _local(self, env_ids):
        env_ids = np.asarray(env_ids, dtype=np.int64)
        per = []
        for ids in self.split:
            mask = np.isin(env_ids, ids)
            per.append((np.flatnonzero(mask), env_ids[mask] - ids[0]))
        return per

    # -- protocol ---------------------------------------------------------------------------
    def reset(self, env_ids, base_pos, base_quat, joint_pos, base_lin_vel=None, base_ang_vel=None,
              joint_vel=None):
        env_ids, base_pos, base_quat, joint_pos, base_lin_vel, base_ang_vel, joint_vel = check_reset_args(
            self.num_envs, self.spec, env_ids, base_pos, base_quat, joint_pos, base_lin_vel, base_ang_vel, joint_vel)
        msgs = []
        for rows, local in self._local(env_ids):
            items = []
            for r, i in zip(rows, local):
                items.append((int(i), (np.asarray(base_pos[r], float), np.asarray(base_quat[r], float),
                                       np.asarray(joint_pos[r], float),
                                       None if base_lin_vel is None else np.asarray(base_lin_vel[r], float),
                                       None if base_ang_vel is None else np.asarray(base_ang_vel[r], float),
                                       None if joint_vel is None else np.asarray(joint_vel[r], float))))
            msgs.append(("reset", items))
        self._call(msgs)

    def step(self, joint_targets, wheel_velocity_targets, wrench=None, substeps=4):
        jt, wv, wrench = check_step_args(self.num_envs, self.spec, joint_targets, wheel_velocity_targets, wrench)
        msgs = [("step", (jt[ids], wv[ids], None if wrench is None else (wrench[0][ids], wrench[1][ids]),
                          substeps)) for ids in self.split]
        self._call(msgs)

    def state(self) -> RobotState:
        parts = self._call([("state", None)] * self.num_workers)
        f = lambda i: np.concatenate([p[i] for p in parts])  # noqa: E731
        return RobotState(base_pos=f(0), base_quat=f(1), base_lin_vel=f(2), base_ang_vel=f(3),
                          joint_pos=f(4), joint_vel=f(5), joint_torque=f(6), contact_forces=f(7),
                          trunk_contact=f(8), foot_pos=f(9))

    def randomize(self, env_ids, params):
        env_ids = np.asarray(env_ids, dtype=np.int64)
        check_params(params, len(env_ids))
        msgs = []
        for rows, local in self._local(env_ids):
            msgs.append(("randomize", (local.tolist(), {k: np.asarray(v)[rows] for k, v in params.items()})))
        self._call(msgs)

    def render(self, env_id=0, width=640, height=480, camera=None):
        w = int(np.searchsorted([ids[-1] for ids in self.split], env_id))
        local = env_id - self.split[w][0]
        return self._ask([self.workers[w]], [("render", (int(local), width, height, camera))])[0]

    def describe(self) -> dict:
        return self._ask(self.workers[:1], [("describe", None)])[0]

    # -- benchmark / snapshot helpers ----------------------------------------------------------
    def raw_step(self, substeps=4):
        self._call([("raw", substeps)] * self.num_workers)

    def get_state(self):
        return self._call([("get_state", None)] * self.num_workers)

    def set_state(self, st):
        self._call([("set_state", s[0]) for s in st])   # each worker's (world state ids, torques)

    def close(self):
        workers, self.workers = getattr(self, "workers", []), []
        for w in workers:
            w.close()

    def __del__(self):
        if getattr(self, "workers", None):
            self.close()
