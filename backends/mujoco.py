"""MuJoCo backend: one compiled model (robot + terrain), `mujoco.batch.Batch` with one
simulation per environment, all cores as threads.

Each policy step runs `substeps` physics steps one at a time so that the shared actuation
function (backends/actuation.py) computes torques at physics rate from the current state;
the base wrench is written to `xfrc_applied` (world frame, at the base CoM) every substep.
Motor actuators take the torque as ctrl (gear 1, no ctrl clipping: the motor model clips).
"""
from __future__ import annotations

import os
import time

import mujoco
import numpy as np
from mujoco import batch as mjb

from .actuation import actuate
from .base import (PHYSICS_DT, Actuators, RobotState, check_params, check_reset_args, check_step_args,
                   restitution_to_dampratio)

ROBOT_CONTYPE, ROBOT_CONAFF = 2, 1     # robot geoms touch terrain, not each other
TERRAIN_CONTYPE, TERRAIN_CONAFF = 1, 2
TERRAIN_FRICTION = 0.1                 # MuJoCo takes the max of two geoms' friction:
                                       # the robot's (randomized) value always wins
CONTACT_TIMECONST = 0.02               # s, solref[0]
TRUNK_FORCE_THRESHOLD = 1.0            # N of ground force that counts as touching


def build_spec(robot_spec, terrain) -> mujoco.MjSpec:
    """MjSpec of robot + terrain, from the robot's URDF."""
    spec = mujoco.MjSpec.from_file(robot_spec.urdf_path)
    spec.compiler.discardvisual = False
    spec.option.timestep = PHYSICS_DT
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 720
    spec.visual.headlight.ambient = [0.45, 0.45, 0.45]
    spec.visual.headlight.diffuse = [0.6, 0.6, 0.6]
    base = spec.body(robot_spec.base_link)
    if base is None:
        raise ValueError(f"base link {robot_spec.base_link!r} not found in {robot_spec.urdf_path}")
    base.add_freejoint(name="root")
    for g in spec.geoms:
        if g.contype or g.conaffinity:   # collision geom (URDF visuals come with 0/0)
            g.contype, g.conaffinity = ROBOT_CONTYPE, ROBOT_CONAFF
            g.friction = [1.0, 0.005, 0.0001]
            g.solref = [CONTACT_TIMECONST, 1.0]
            g.condim = 3
    for jname, arm, damp, eff in zip(robot_spec.joint_names, robot_spec.armature,
                                     robot_spec.damping, robot_spec.effort_limit):
        j = spec.joint(jname)
        if j is None:
            raise ValueError(f"joint {jname!r} not found in {robot_spec.urdf_path}")
        j.armature = arm
        j.damping = [damp, 0.0, 0.0]
        act = spec.add_actuator(name=f"motor_{jname}", target=jname,
                                trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.gainprm[0] = 1.0
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    # an accelerometer makes MuJoCo compute cfrc_ext (contact wrench per body) every step
    base.add_site(name="imu")
    spec.add_sensor(name="imu_acc", type=mujoco.mjtSensor.mjSENS_ACCELEROMETER,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname="imu")
    # terrain
    spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=512, height=512,
                     rgb1=[0.35, 0.42, 0.48], rgb2=[0.28, 0.33, 0.38])
    spec.add_material(name="ground", textures=["", "grid"], texrepeat=[1, 1], texuniform=True)
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, width=256, height=256,
                     rgb1=[0.6, 0.75, 0.9], rgb2=[0.95, 0.97, 1.0])
    wb = spec.worldbody
    wb.add_light(pos=[0, 0, 6], dir=[0.3, 0.2, -1], diffuse=[0.5, 0.5, 0.5], castshadow=False,
                 type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    common = dict(contype=TERRAIN_CONTYPE, conaffinity=TERRAIN_CONAFF, material="ground",
                  friction=[TERRAIN_FRICTION, 0.005, 0.0001], solmix=1e-6)
    if terrain.is_flat:
        sx, sy = terrain.size / 2
        wb.add_geom(name="terrain", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[sx, sy, 0.1],
                    pos=[*(terrain.origin + terrain.size / 2), 0.0], **common)
    else:
        h = terrain.heights
        lo, hi = float(h.min()), float(h.max())
        nx, ny = h.shape
        sx, sy = terrain.size / 2
        # hfield data is (nrow = y, ncol = x), normalized to [0, 1] of the elevation
        data = ((h - lo) / (hi - lo)).T.ravel()
        spec.add_hfield(name="terrain", nrow=ny, ncol=nx, size=[sx, sy, hi - lo, 0.5],
                        userdata=data.tolist())
        wb.add_geom(name="terrain", type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname="terrain",
                    pos=[*(terrain.origin + terrain.size / 2), lo], **common)
    return spec


def _as_slice(idx):
    idx = np.asarray(idx)
    if len(idx) and np.all(np.diff(idx) == 1):
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


class MujocoBackend:
    name = "mujoco"

    def __init__(self, robot_spec, terrain, num_envs, seed=0, nthread=0, env_tiles=None):
        # env_tiles (where each env spawns) is unused: all envs share one compiled heightfield
        self.spec, self.terrain, self.num_envs = robot_spec, terrain, num_envs
        self.model = build_spec(robot_spec, terrain).compile()
        self.batch = mjb.Batch(self.model, num_envs, nthread=nthread, persistent=True)
        m = self.model
        self.total_mass = float(m.body_subtreemass[m.body(robot_spec.base_link).id])
        jids = [m.joint(j).id for j in robot_spec.joint_names]
        self.qadr = np.array([m.jnt_qposadr[j] for j in jids])
        self.vadr = np.array([m.jnt_dofadr[j] for j in jids])
        self.act_ids = np.array([m.actuator(f"motor_{j}").id for j in robot_spec.joint_names])
        # contiguous index sets become slices (views, no gather) on the hot path
        self.qsl, self.vsl, self.asl = (_as_slice(x) for x in (self.qadr, self.vadr, self.act_ids))
        self.base_id = m.body(robot_spec.base_link).id
        self.foot_ids = np.array([m.body(b).id for b in robot_spec.foot_links])
        self.trunk_ids = np.array([m.body(b).id for b in robot_spec.trunk_links])
        self.robot_bodies = slice(1, m.nbody)     # every body but the world (which holds the terrain)
        self.robot_geoms = np.flatnonzero(m.geom_contype == ROBOT_CONTYPE)
        b = self.batch
        self.qpos, self.qvel = b.bind("qpos"), b.bind("qvel")
        self.ctrl, self.xfrc = b.bind("ctrl"), b.bind("xfrc_applied")
        self.cfrc_ext, self.xpos = b.bind("cfrc_ext"), b.bind("xpos")
        self.time = b.bind("time")
        self.failed = np.zeros(num_envs, dtype=bool)
        self.act = Actuators(robot_spec, num_envs)
        self._renderers = {}
        self.all_ids = np.arange(num_envs)
        b.forward()

    # -- protocol ---------------------------------------------------------------------
    def reset(self, env_ids, base_pos, base_quat, joint_pos, base_lin_vel=None,
              base_ang_vel=None, joint_vel=None):
        ids, base_pos, base_quat, joint_pos, base_lin_vel, base_ang_vel, joint_vel = check_reset_args(
            self.num_envs, self.spec, env_ids, base_pos, base_quat, joint_pos, base_lin_vel, base_ang_vel, joint_vel)
        n = len(ids)
        if n == 0:
            return
        self.batch.reset(ids, stage=mujoco.mjtStage.mjSTAGE_NONE)
        qpos = self.qpos[ids]
        qpos[:, 0:3], qpos[:, 3:7] = base_pos, base_quat
        qpos[:, self.qadr] = joint_pos
        qvel = np.zeros((n, self.model.nv))
        if base_lin_vel is not None:
            qvel[:, 0:3] = base_lin_vel
        if base_ang_vel is not None:
            qvel[:, 3:6] = base_ang_vel
        if joint_vel is not None:
            qvel[:, self.vadr] = joint_vel
        self.qpos[ids], self.qvel[ids] = qpos, qvel
        self.act.torque[ids] = 0.0
        self.failed[ids] = False
        self.batch.forward(ids)

    def step(self, joint_targets, wheel_velocity_targets, wrench=None, substeps=4):
        n = self.num_envs
        jt, wv, wrench = check_step_args(n, self.spec, joint_targets, wheel_velocity_targets, wrench)
        a = self.act
        a.set_targets(jt, wv)
        self.xfrc[:, self.robot_bodies] = 0.0
        if wrench is not None:
            self.xfrc[:, self.base_id, 0:3] += wrench[0]
            self.xfrc[:, self.base_id, 3:6] += wrench[1]
        t0 = self.time.copy()
        for _ in range(substeps):
            tau = actuate(a.q_target, a.v_target, self.qpos[:, self.qsl], self.qvel[:, self.vsl],
                          a.kp, a.kd, a.wheel_mask, a.effort, a.vmax, a.strength)
            self.ctrl[:, self.asl] = tau
            self.batch.step(nstep=1)
        a.torque[:] = tau
        # MuJoCo resets a simulation whose accelerations blow up (time restarts at 0)
        self.failed = self.time < t0 + 0.5 * substeps * PHYSICS_DT

    def describe(self) -> dict:
        """Masses (kg), principal inertias (kg m^2), joint limits (rad) and efforts by name."""
        m = self.model
        links = {m.body(i).name: i for i in range(1, m.nbody)}
        out = {"link_mass": {k: float(m.body_mass[i]) for k, i in links.items()},
               "link_inertia": {k: sorted(float(x) for x in m.body_inertia[i]) for k, i in links.items()},
               "joint_limits": {}, "total_mass": self.total_mass}
        for j in self.spec.joint_names:
            jid = m.joint(j).id
            out["joint_limits"][j] = [float(x) for x in m.jnt_range[jid]] if m.jnt_limited[jid] else None
        return out

    # -- benchmark / snapshot helpers (not part of the protocol) ---------------------------
    def raw_step(self, substeps=4):
        for _ in range(substeps):
            self.batch.step(nstep=1)

    def get_state(self):
        return {k: self.batch.bind(k).copy() for k in ("qpos", "qvel", "qacc_warmstart", "ctrl",
                                                       "xfrc_applied", "time")}

    def set_state(self, st):
        for k, v in st.items():
            self.batch.bind(k)[:] = v
        self.batch.forward()

    RANDOMIZED_FIELDS = ("geom_friction", "geom_solref", "body_mass", "body_ipos")

    def full_state(self) -> dict:
        """Everything that determines the next steps: sim state, per-env model fields, gains."""
        d = {"sim": self.get_state(), "model": {}}
        for f in self.RANDOMIZED_FIELDS:
            v = self.batch.expanded(f)
            if v is not None:
                d["model"][f] = np.array(v)
        a = self.act
        d["act"] = {"kp": a.kp.copy(), "kd": a.kd.copy(), "strength": a.strength.copy(), "vmax": a.vmax.copy(),
                    "torque": a.torque.copy(), "q_target": a.q_target.copy(), "v_target": a.v_target.copy()}
        return d

    def load_full_state(self, d):
        for f, v in d["model"].items():
            self.batch.expand(f)[:] = v
        if any(f in d["model"] for f in ("body_mass", "body_ipos")):
            self.batch.set_const()
        for k, v in d["act"].items():
            getattr(self.act, k)[:] = v
        self.set_state(d["sim"])

    @property
    def nthread(self):
        return self.batch.nthread

    def raw_single_thread_rate(self, snapshot, nsteps):
        b1 = mjb.Batch(self.model, self.num_envs, nthread=1, persistent=True)
        for k, v in snapshot.items():
            b1.bind(k)[:] = v
        b1.forward()
        best = np.inf
        for _ in range(2):
            t0 = time.perf_counter()
            for _ in range(nsteps):
                b1.step(nstep=1)
            best = min(best, time.perf_counter() - t0)
        return self.num_envs * nsteps / best

    def raw_fused_rate(self, snapshot, steps, substeps):
        self.set_state(snapshot)
        t0 = time.perf_counter()
        for _ in range(steps):
            self.batch.step(nstep=substeps)
        return self.num_envs * steps * substeps / (time.perf_counter() - t0)

    def state(self) -> RobotState:
        qpos, qvel = self.qpos, self.qvel
        cf = self.cfrc_ext
        # cfrc_ext includes xfrc_applied (the assist wrench, the lift): only the ground's part counts
        trunk_f = cf[:, self.trunk_ids, 3:6] - self.xfrc[:, self.trunk_ids, 0:3]
        return RobotState(
            base_pos=qpos[:, 0:3].copy(), base_quat=qpos[:, 3:7].copy(),
            base_lin_vel=qvel[:, 0:3].copy(), base_ang_vel=qvel[:, 3:6].copy(),
            joint_pos=qpos[:, self.qadr].copy(), joint_vel=qvel[:, self.vadr].copy(),
            joint_torque=self.act.torque.copy(),
            contact_forces=cf[:, self.foot_ids, 3:6].copy(),
            trunk_contact=np.linalg.norm(trunk_f, axis=-1).max(-1) > TRUNK_FORCE_THRESHOLD,
            foot_pos=self.xpos[:, self.foot_ids].copy(),
            sim_failed=self.failed.copy(),
        )

    def randomize(self, env_ids, params):
        ids = np.asarray(env_ids, dtype=np.int64)
        check_params(params, len(ids))
        b, g = self.batch, self.robot_geoms
        if "friction" in params:
            fr = b.expand("geom_friction")
            fr[np.ix_(ids, g, [0])] = np.asarray(params["friction"])[:, None, None]
        if "restitution" in params:
            sr = b.expand("geom_solref")
            sr[np.ix_(ids, g, [1])] = restitution_to_dampratio(params["restitution"])[:, None, None]
        inertial = False
        if "base_mass_offset" in params:
            bm = b.expand("body_mass")
            bm[ids, self.base_id] = self.model.body_mass[self.base_id] + np.asarray(params["base_mass_offset"])
            inertial = True
        if "base_com_offset" in params:
            ip = b.expand("body_ipos")
            ip[ids, self.base_id] = self.model.body_ipos[self.base_id] + np.asarray(params["base_com_offset"])
            inertial = True
        if inertial:
            b.set_const(ids)
        self.act.randomize(ids, params)

    def render(self, env_id=0, width=640, height=480, camera=None):
        os.environ.setdefault("MUJOCO_GL", "egl")
        key = (width, height)
        if key not in self._renderers:
            self._renderers[key] = (mujoco.Renderer(self.model, height, width), mujoco.MjData(self.model))
        r, data = self._renderers[key]
        self.batch.get_data(env_id, data)
        mujoco.mj_forward(self.model, data)
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = data.qpos[0:3]
        cam.lookat[2] = max(cam.lookat[2], self.terrain.height_at(data.qpos[0], data.qpos[1]) + 0.3)
        cam.distance, cam.azimuth, cam.elevation = (camera or {}).get("distance", 2.6), \
            (camera or {}).get("azimuth", 120.0), (camera or {}).get("elevation", -18.0)
        r.update_scene(data, cam)
        return r.render().copy()

    def close(self):
        for r, _ in self._renderers.values():
            r.close()
        self._renderers.clear()
