"""The fall-recovery task, vectorized over a backend: policy 50 Hz, physics 200 Hz.

Observation groups (wheeled biped sizes; J joints, L leg joints, F feet):

`o_t` policy observation (31 = 3 + 3 + 3 + L + J + J):
| slots    | content                                  | scale | units      |
|----------|------------------------------------------|-------|------------|
| 0:3      | base angular velocity, body frame        | 0.25  | rad/s      |
| 3:6      | projected gravity, body frame            | 1     | unit       |
| 6:9      | command vx, vy, yaw rate                 | 2,2,0.25 | m/s, rad/s |
| 9:9+L    | leg joint positions minus default        | 1     | rad        |
| +J       | joint velocities (legs and wheels)       | 0.05  | rad/s      |
| +J       | previous action                          | 1     | -          |
(The paper's 34 carries 3 zero slots for linear velocity; they are omitted here.)

`x_t` teacher (privileged) input (26 = 3F + 1 + 13 + 6):
| slots  | content                                         | scale  | units |
|--------|-------------------------------------------------|--------|-------|
| 0:3F   | wheel/foot contact forces, world                | 0.01   | N     |
| +1     | base height above ground                        | 1      | m     |
| +3     | base position relative to the spawn point       | 1      | m     |
| +4     | base quaternion (w, x, y, z)                    | 1      | -     |
| +3     | base linear velocity, world                     | 1      | m/s   |
| +3     | base angular velocity, body                     | 0.25   | rad/s |
| +3     | applied assist force / F_max                    | 1      | -     |
| +3     | applied assist torque / T_max                   | 1      | -     |

`s_t` critic state (191 = 187 + 1 + 3): base z minus the ground height at 17 x 11 points
(x in [-0.8, 0.8], y in [-0.5, 0.5], 0.1 m, base-yaw frame; clipped to [-1, 1.5] m), base
height (m), true base linear velocity in the body frame (m/s). With `assist_observed="critic"`
the assist wrench's six slots move from x_t (left zero there) to the end of s_t (197).

Student input: the last H = 5 `o_t`, oldest first, zeroed at reset, one frame per step.

Actions (J): legs q* = q0 + scale * a (or q + beta * scale * a with relative actions), wheels
v* = scale * a (|a| = 1 ~ 10 rad/s ~ 0.9 m/s); clipped to +-action_clip.

Left-right mirror of every group above and of the action: `mirror_maps()` (signed
permutations, `symmetry.py`).

Training-only options (`TaskConfig`; the evaluation protocol switches them all off):
| option           | effect                                                                   |
|------------------|--------------------------------------------------------------------------|
| stagger_start    | first episodes start at a random step (desynchronized resets)            |
| assist_dropout   | fraction of episodes with no assistance at all                           |
| assist_spread    | each assisted episode's time factor max(0, s - spread v), v ~ U(0, 1)    |
| assist_per_pose  | one adaptive s per fallen pose, each by the band on its own episodes     |
| assist_split_below | one s until it first falls to this, then one per pose (each from it)   |
| assist_motor_speed | K: each assisted episode's motor no-load speeds x (1 + K s_ep)         |
| pose_curriculum  | poses sampled with weight 1 - smoothed success + 0.2                     |
| rise_starts      | fraction of resets from a state recorded part-way up an earlier rise,     |
|                  | unassisted, actuated at once, outside the rise statistics (rise_starts.py)|
| rise_start_mirror| each committed rise also enters the bank as its mirror image (y -> -y)   |
| rise_start_draw  | "uniform" over the bank, or "frontier": start heights got up from about  |
|                  | half the time drawn most (a reverse curriculum; rise_starts.py)          |
| episode_success  | when a finished episode counts as a success for the training statistics: |
|                  | "end_height" (base above h_succ at its end) or "rose_and_held" (the      |
|                  | evaluation's rule: rose above h_succ, never below h_fall afterwards)     |
| initial_stage    | stage the reward schedule starts in (continuing a staged run)            |
| stage_heights    | h1, h2, h3 (m) in place of the robot's: each stage's target and the 2/3  |
|                  | rule's thresholds (StageSchedule)                                        |
| reward_weights   | (term, w0, w1, w2) rows in place of Table II's (None = off in a stage),  |
|                  | or weighing a term outside it (rewards.EXTRA_TERMS: height_floor)         |
| reward_poses     | (term, poses) rows: the term counts only in episodes from those poses    |
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

import backends
import robots
from backends.base import check_finite_rows

from .config import GROUND_FRICTION, GROUND_RESTITUTION, MIRROR_POSES, POSES, TaskConfig
from .force import AdaptiveScale, ForceCurriculum, assist_costs, assist_wrench, time_factor
from .metrics import track_success
from .rewards import TABLE_II, RewardInputs, RewardTable, StageSchedule
from .rise_starts import RiseStateBank, pack, state_dim, state_mirror, unpack
from .rotations import projected_gravity, quat_from_euler, quat_rotate_inverse, yaw_of
from .symmetry import POLAR, PSEUDO, QUAT, SignedPermutation, grid_mirror, joint_mirror, link_mirror, vectors
from backends.terrain import Terrain

POLICY_DT = 0.02
DECIMATION = 4
POSE_EULER = {"front": (0.0, np.pi / 2), "back": (0.0, -np.pi / 2),
              "left": (-np.pi / 2, 0.0), "right": (np.pi / 2, 0.0)}   # (roll, pitch)
GRID_X = np.linspace(-0.8, 0.8, 17)
GRID_Y = np.linspace(-0.5, 0.5, 11)
CONTACT_THRESHOLD = 1.0  # N
RISE_RECORD_EVERY = 5    # policy steps between recorded rise states (0.1 s)
RISE_BANK_MIN = 64       # recorded states before a reset may start from one
_GRID = tuple(g.ravel()[None] for g in np.meshgrid(GRID_X, GRID_Y, indexing="ij"))


def observation_dims(spec, cfg) -> dict:
    """Sizes of the observation groups for a robot and task configuration, the one place they
    are computed: the task's observations and the networks rebuilt from a checkpoint both read
    them (a second copy in the evaluation once missed assist_observed's six critic slots)."""
    policy = 9 + len(spec.leg_idx) + 2 * spec.num_joints
    return {"policy": policy,
            "teacher": 3 * len(spec.foot_links) + 1 + 13 + 6,
            "critic": len(GRID_X) * len(GRID_Y) + 1 + 3 + (6 if cfg.assist_observed == "critic" else 0),
            "history": policy * cfg.history}


def policy_obs_layout(spec) -> list[dict]:
    """o_t's slots as data (the docstring's table): each group's name, first slot, slot count,
    scale (the observation is the quantity times the scale), unit and, for joint groups, the
    joint of each slot. `export.py` writes it into exported policies; `tests/test_workflow.py`
    checks it against `FallRecoveryTask._observe`."""
    legs = [spec.joint_names[i] for i in spec.leg_idx]
    joints = list(spec.joint_names)
    rows = [("base_ang_vel", 3, [0.25] * 3, "rad/s, body frame", None),
            ("projected_gravity", 3, [1.0] * 3, "unit vector, body frame", None),
            ("command", 3, [2.0, 2.0, 0.25], "vx m/s, vy m/s, yaw rate rad/s (0 in the evaluation protocol)", None),
            ("leg_joint_pos_minus_default", len(legs), [1.0] * len(legs), "rad", legs),
            ("joint_vel", len(joints), [0.05] * len(joints), "rad/s", joints),
            ("previous_action", len(joints), [1.0] * len(joints), "the last action, clipped (0 in the "
                                                                     "first 0.6 s)", joints)]
    out, start = [], 0
    for name, n, scale, unit, names in rows:
        out.append({"name": name, "start": start, "size": n, "scale": scale, "unit": unit, "joints": names})
        start += n
    return out


def _combine_with_ground(robot_value, ground_value, combine):
    """The contact coefficient for a DR sample of the robot's: "average" = PhysX's default
    combine mode in the paper's IsaacGym, (robot + ground) / 2; "robot" = the sample as is."""
    v = np.asarray(robot_value, dtype=float)
    return (v + ground_value) / 2.0 if combine == "average" else v


def contact_friction(robot_mu, combine="average"):
    """Contact friction for the DR table's robot friction (both backends apply the coefficient
    they are given to the robot-ground contact: MuJoCo's max rule against a 0.1 terrain,
    PyBullet's product with a 1.0 ground); the paper's ground friction is legged_gym's 1.0."""
    return _combine_with_ground(robot_mu, GROUND_FRICTION, combine)


def contact_restitution(robot_e, combine="average"):
    """Contact restitution for the DR table's robot restitution (PyBullet multiplies it with a
    1.0 ground, i.e. applies it as is; MuJoCo maps it onto the contact damping ratio); the
    paper's ground restitution is legged_gym's 0.0."""
    return _combine_with_ground(robot_e, GROUND_RESTITUTION, combine)


class FallRecoveryTask:
    """Batched numpy task. `step(actions)` -> (obs dict, reward, terminated, truncated, info)."""

    def __init__(self, cfg: TaskConfig, backend=None):
        self.cfg = cfg
        self.spec = robots.get(cfg.robot)
        self.terrain = Terrain.make(cfg.terrain, levels=cfg.terrain_levels, seed=cfg.seed)
        n = self.num_envs = cfg.num_envs
        # evaluation cycles the poses over the env index: blocks of four envs per tile cross
        # every pose with every tile (terrain level) instead of tying pose k to tiles k mod 4
        self.spawn, self.tile = self.terrain.spawn_points(n, cfg.spawn_type,
                                                          block=len(POSES) if cfg.balanced_poses else 1)
        self.backend = backend or backends.make(cfg.backend, self.spec, self.terrain, n, cfg.seed,
                                                env_tiles=self.tile)
        self.rng = np.random.default_rng(cfg.seed)
        sp = self.spec
        self.J = sp.num_joints
        self.leg_idx, self.wheel_idx = sp.leg_idx, sp.wheel_idx
        self.q0 = sp.arr("default_joint_pos")
        self.scale = sp.arr("action_scale")
        self.mass = float(getattr(self.backend, "total_mass", sp.total_mass) or sp.total_mass)
        self.weight = self.mass * 9.81
        left = [i for i, j in enumerate(sp.joint_names) if j.startswith("left_") and i in self.leg_idx
                and any(k in j for k in ("hip", "knee", "ankle", "femur", "tibia"))]
        self.left_idx = np.array(left)
        # the left-right mirror of the joints (partner, sign from the URDF axis): leg_bias's
        # mirrored right leg and `mirror_maps`
        self.joint_mirror = joint_mirror(sp.joint_names, self._roll_axis_joints())
        self.right_idx = self.joint_mirror.perm[self.left_idx]
        self.mirror = self.joint_mirror.sign[self.left_idx]
        self.is_student = np.zeros(n, dtype=bool)
        n_student = int(round(cfg.student_fraction * n))
        if n_student:
            self.is_student[n - n_student:] = True
        # Table II, with TaskConfig.reward_weights' rows in place of its own
        self.rewards = RewardTable({**TABLE_II, **{r[0]: tuple(r[1:]) for r in cfg.reward_weights}}, dt=POLICY_DT,
                                   pose_masks={t: np.isin(POSES, ps) for t, ps in cfg.reward_poses})
        # h1, h2, h3 live in the schedule (TaskConfig.stage_heights, or the robot's)
        self.schedule = StageSchedule(cfg.stage_heights if cfg.stage_heights is not None else sp.stage_heights,
                                      cfg.force_gate_mg * self.weight,
                                      allow_regression=cfg.allow_stage_regression,
                                      single_stage=cfg.single_stage,
                                      force_gate_stage1=cfg.force_gate_mg_stage1 * self.weight)
        if cfg.single_stage is None:
            self.schedule.stage = cfg.initial_stage     # continuing a staged run from its weights
        self.curriculum = ForceCurriculum(cfg.curriculum) if cfg.assist == "curriculum" else None
        self.iteration = 0
        self.adaptive = AdaptiveScale(cfg.force) if cfg.force.schedule == "adaptive" else None
        # assist_per_pose: one AdaptiveScale per pose (POSES order); `adaptive` then stays unused
        self.pose_adaptive = [AdaptiveScale(cfg.force) for _ in POSES] if cfg.assist_per_pose else None
        self.sim_failures = 0
        self.max_steps = int(round(cfg.episode_s / POLICY_DT))
        self.unactuated_steps = int(round(cfg.unactuated_s / POLICY_DT))
        self.idle_steps = int(round(cfg.idle_s / POLICY_DT))
        # per-env buffers
        self.t = np.zeros(n, dtype=np.int64)
        self.idle = np.zeros(n, dtype=np.int64)
        self.action = np.zeros((n, self.J))
        self.last_action = np.zeros((n, self.J))
        self.last_last_action = np.zeros((n, self.J))
        self.last_qvel = np.zeros((n, self.J))
        self.commands = np.zeros((n, 3))
        self.force = np.zeros((n, 3))
        self.torque = np.zeros((n, 3))
        self.history = np.zeros((n, cfg.history, self.obs_dim))
        self._stats = np.zeros(4)  # sum(h > h1), sum(h > h2), sum |F|, count
        self._stats_helped = np.zeros(2)  # the assisted episodes' sum(h > h2), count
        self.pose_idx = np.zeros(n, dtype=np.int64)
        self.assist_on = np.ones(n, dtype=bool)
        self.assist_offset = np.zeros(n)       # per-episode v of assist_spread: s_env = max(0, s - spread v)
        self.in_first_episode = np.ones(n, dtype=bool)
        self._ep_stats_pose = np.zeros((4, 2))  # per pose: finished assisted episodes, of those successful (episode_success)
        self._ep_stats_off = np.zeros(2)       # the same for the unassisted (assist dropout) episodes, all poses
        # the evaluation's success rule per running episode (TaskConfig.episode_success
        # "rose_and_held"): base rose above h_succ, and fell below h_fall after that
        self._ep_rose = np.zeros(n, dtype=bool)
        self._ep_fell_after = np.zeros(n, dtype=bool)
        self.pose_success = np.full(4, 0.5)   # smoothed success per pose (TaskConfig.episode_success's rule)
        # rise-state starts (TaskConfig.rise_starts): which episodes began from a recorded rise
        # state, whether this episode's rise is already in the bank, and their episodes' results
        self.rise_start = np.zeros(n, dtype=bool)
        self._rise_reached = np.zeros(n, dtype=bool)
        self._ep_stats_rise = np.zeros(2)
        self.rise_bank = (RiseStateBank(n, state_dim(self.J), self.max_steps // RISE_RECORD_EVERY + 1,
                                        cfg.rise_start_capacity, self.spec.success_height, cfg.rise_start_draw)
                          if cfg.rise_starts > 0 else None)
        self.rise_bin = np.zeros(n, dtype=np.int64)   # a rise start's start-height bin
        # TaskConfig.rise_start_mirror: (row map, pose map) of each rise's mirror image
        self._rise_mirror = ((state_mirror(self.joint_mirror), np.array([POSES.index(p) for p in MIRROR_POSES]))
                             if cfg.rise_start_mirror else None)
        self.state = None
        self.reset_all()

    # -- sizes ----------------------------------------------------------------------------
    @property
    def obs_dim(self):
        return observation_dims(self.spec, self.cfg)["policy"]

    @property
    def teacher_dim(self):
        return observation_dims(self.spec, self.cfg)["teacher"]

    @property
    def critic_dim(self):
        return observation_dims(self.spec, self.cfg)["critic"]

    @property
    def action_dim(self):
        return self.J

    @property
    def stage(self):
        return self.schedule.stage

    # -- resets -----------------------------------------------------------------------------
    def reset_all(self):
        self._reset(np.arange(self.num_envs))
        self.in_first_episode[:] = True
        if self.cfg.stagger_start:
            # desynchronize the episodes (rsl_rl's random initial episode length): otherwise every
            # env rises in the same rollouts, every 10 s, and the rollout statistics oscillate
            self.t[:] = self.rng.integers(0, self.max_steps, size=self.num_envs)
        self.state = self.backend.state()
        self._refresh_derived()
        obs = self._observe(np.arange(self.num_envs))
        self.history[:] = 0.0
        self.history[:, -1] = obs["policy"]
        obs["history"] = self.history.reshape(self.num_envs, -1).copy()
        self.obs = obs
        return obs

    def _sample_poses(self, ids):
        k = len(ids)
        if self.cfg.pose is not None:
            allowed = [POSES.index(q) for q in self.cfg.pose.split("+")]
            if len(allowed) == 1:
                return [self.cfg.pose] * k
            w = None
            if self.cfg.pose_curriculum:
                w = self.pose_weights[allowed] / self.pose_weights[allowed].sum()
            return [POSES[i] for i in self.rng.choice(allowed, size=k, p=w)]
        if self.cfg.balanced_poses:
            return [POSES[i % 4] for i in ids]
        if self.cfg.pose_curriculum:
            return [POSES[i] for i in self.rng.choice(4, size=k, p=self.pose_weights)]
        return [POSES[i] for i in self.rng.integers(0, 4, size=k)]

    @property
    def pose_weights(self):
        """Pose curriculum: sampling weight 1 - success + 0.2 (smoothed success per pose), so
        the poses the policy still fails get the samples and none is dropped."""
        w = 1.0 - self.pose_success + 0.2
        return w / w.sum()

    def episode_succeeded(self, ids, final_height):
        """Which finished episodes `ids` count as successes (TaskConfig.episode_success): the base
        above h_succ at the end, or the evaluation's rule (rose above h_succ, never below h_fall
        afterwards). Call before the envs are reset."""
        if self.cfg.episode_success == "rose_and_held":
            return self._ep_rose[ids] & ~self._ep_fell_after[ids]
        return final_height > self.spec.success_height

    def _track_poses(self, ids, ok):
        """Update the smoothed success per pose from the finished episodes' successes `ok`."""
        p = self.pose_idx[ids]
        for i in range(4):
            m = p == i
            if np.any(m):
                self.pose_success[i] += 0.05 * (float(ok[m].mean()) - self.pose_success[i])

    def _reset(self, ids):
        k = len(ids)
        if k == 0:
            return
        r, c = self.rng, self.cfg
        dr = c.dr
        noise = r.uniform(-dr.euler_noise, dr.euler_noise, size=(k, 3))
        if c.standing_reset:
            roll, pitch = noise[:, 0] * 0.3, noise[:, 1] * 0.3
            z = self.spec.nominal_height + 0.03
            joints = np.tile(self.q0, (k, 1))
        else:
            poses = self._sample_poses(ids)
            self.pose_idx[ids] = [POSES.index(p) for p in poses]
            base = np.array([POSE_EULER[p] for p in poses])
            roll, pitch = base[:, 0] + noise[:, 0], base[:, 1] + noise[:, 1]
            z = self.spec.lying_height_max + 0.05
            joints = self.q0 * r.uniform(*dr.joint_scale, size=(k, self.J))
            lo, hi = self._joint_limits()
            joints = np.clip(joints, lo, hi)
        yaw = noise[:, 2]
        quat = quat_from_euler(roll, pitch, yaw)
        pos = self.spawn[ids].copy()
        pos[:, 2] += z
        vel = r.uniform(-dr.base_vel, dr.base_vel, size=(k, 2, 3)) * (not c.standing_reset)
        self.backend.reset(ids, pos, quat, joints, vel[:, 0], vel[:, 1], np.zeros((k, self.J)))
        # one randomize call per reset: the DR draws (in their order) and the motor headroom
        params = {}
        if c.randomize:
            params.update({
                "friction": contact_friction(r.uniform(*dr.friction, k), c.friction_combine),
                "restitution": contact_restitution(r.uniform(*dr.restitution, k), c.restitution_combine),
                "base_mass_offset": r.uniform(*dr.base_mass, k),
                "base_com_offset": np.stack([r.uniform(*dr.com_x, k), r.uniform(*dr.com_y, k),
                                             r.uniform(*dr.com_z, k)], -1),
                "kp_scale": r.uniform(*dr.kp_kd_scale, k), "kd_scale": r.uniform(*dr.kp_kd_scale, k),
                "motor_strength": r.uniform(*dr.motor_strength, k)})
        self.t[ids] = 0
        self.idle[ids] = 0
        self.in_first_episode[ids] = False    # reset_all sets it again for the initial episodes
        # assist dropout: a fraction of the training episodes get no assistance at all, so the
        # unassisted rise is practised (and rewarded) all along, not only once s reaches 0
        self.assist_on[ids] = self.rng.random(k) >= c.assist_dropout if c.assist_dropout > 0 else True
        # assist spread: the episodes span the levels between s - spread and s, so the ones just
        # below the level the policy still needs are always there to learn from
        self.assist_offset[ids] = self.rng.random(k) if c.assist_spread > 0 else 0.0
        self.rise_start[ids] = False
        self._rise_reached[ids] = False
        self._ep_rose[ids] = False
        self._ep_fell_after[ids] = False
        if self.rise_bank is not None:
            self._rise_from_bank(ids)
        if c.assist_motor_speed > 0:
            # motor headroom comes off with the force: the droop of the torque-speed line is what
            # turned a policy that rose from its back in 100 % of trials without it into 5 %
            # (docs/notebook/sixty_minute_attempts.md, "Where the 60-minute bar comes from"); s_ep is fixed for the episode
            params["velocity_limit_scale"] = 1.0 + c.assist_motor_speed * self.episode_force_scale(ids)
        if params:
            self.backend.randomize(ids, params)
        self.action[ids] = self.last_action[ids] = self.last_last_action[ids] = 0.0
        self.last_qvel[ids] = 0.0
        self.force[ids] = self.torque[ids] = 0.0
        self.history[ids] = 0.0
        self.commands[ids] = 0.0
        if c.fixed_command is not None:
            self.commands[ids] = c.fixed_command
        elif c.commands and self.stage == 2:
            self.commands[ids, 0] = r.uniform(-c.max_lin_cmd, c.max_lin_cmd, k)
            self.commands[ids, 2] = r.uniform(-c.max_yaw_cmd, c.max_yaw_cmd, k)

    def _rise_from_bank(self, ids):
        """Restart a `rise_starts` fraction of `ids` from recorded rise states (rise_starts.py):
        unassisted, actuated at once, the origin pose kept for the per-pose logs only."""
        bank = self.rise_bank
        bank.clear(ids)
        if bank.size < RISE_BANK_MIN:
            return
        use = ids[self.rng.random(len(ids)) < self.cfg.rise_starts]
        if len(use) == 0:
            return
        rows, poses, self.rise_bin[use] = bank.draw(len(use), self.rng)
        self.backend.reset(use, **unpack(rows, self.J, self.spawn[use]))
        self.rise_start[use] = True
        self.pose_idx[use] = poses
        self.assist_on[use] = False
        self.t[use] = self.unactuated_steps

    def _record_rises(self, ok_state):
        """Append every rising episode's state each RISE_RECORD_EVERY actuated steps; an episode
        that first reaches the success height puts its trace into the bank. Episodes that began
        from the bank are not recorded (their rise did not start lying)."""
        bank, sp = self.rise_bank, self.spec
        live = ok_state & ~self.rise_start & ~self._rise_reached & (self.t > self.unactuated_steps)
        up = np.flatnonzero(live & (self.height > sp.success_height))
        if len(up):
            bank.commit(up, self.pose_idx[up], self._rise_mirror)
            self._rise_reached[up] = True
        rec = np.flatnonzero(live & (self.height <= sp.success_height)
                             & ((self.t - self.unactuated_steps) % RISE_RECORD_EVERY == 1))
        if len(rec):
            bank.record(rec, pack(self.state, rec, self.spawn[rec]))

    def _urdf_joints(self) -> dict:
        """Each spec joint's `<joint>` element text in the URDF ("" when absent), read once."""
        if not hasattr(self, "_urdf_joint_text"):
            text = Path(self.spec.urdf_path).read_text()
            found = {j: re.search(rf'<joint name="{j}"[^>]*>.*?</joint>', text, re.S) for j in self.spec.joint_names}
            self._urdf_joint_text = {j: m.group(0) if m else "" for j, m in found.items()}
        return self._urdf_joint_text

    def _joint_limits(self):
        if not hasattr(self, "_limits"):
            lo, hi = np.full(self.J, -np.inf), np.full(self.J, np.inf)
            for i, j in enumerate(self.spec.joint_names):
                lim = re.search(r'lower="([^"]+)" upper="([^"]+)"', self._urdf_joints()[j])
                if lim:
                    lo[i], hi[i] = float(lim.group(1)), float(lim.group(2))
            self._limits = (lo, hi)
        return self._limits

    def _roll_axis_joints(self):
        """Joints whose axis (from the URDF) is not along y: their angle changes sign in a mirror."""
        out = []
        for j in self.spec.joint_names:
            ax = re.search(r'<axis xyz="([^"]+)"', self._urdf_joints()[j])
            axis = np.array([float(v) for v in ax.group(1).split()]) if ax else np.array([1.0, 0.0, 0.0])
            if abs(axis[1]) < 0.5:
                out.append(j)
        return tuple(out)

    def mirror_maps(self) -> dict:
        """The left-right mirror of each observation group and of the action as signed
        permutations (`symmetry.py`; slot layouts in this module's docstring)."""
        sp, joints = self.spec, self.joint_mirror
        legs = list(self.leg_idx)
        leg_perm = np.array([legs.index(joints.perm[i]) for i in legs])
        leg = SignedPermutation(leg_perm, joints.sign[legs])
        sg = SignedPermutation.signs
        policy = SignedPermutation.concat(sg(PSEUDO), sg(POLAR), sg((1.0, -1.0, -1.0)), leg, joints, joints)
        wrench = SignedPermutation.concat(sg(POLAR), sg(PSEUDO))
        teacher = SignedPermutation.concat(
            vectors(link_mirror(sp.foot_links), POLAR), sg((1.0,)), sg(POLAR), sg(QUAT), sg(POLAR), sg(PSEUDO),
            wrench)
        critic = [grid_mirror(len(GRID_X), len(GRID_Y)), sg((1.0,)), sg(POLAR)]
        if self.cfg.assist_observed == "critic":
            critic.append(wrench)
        maps = {"policy": policy, "teacher": teacher, "critic": SignedPermutation.concat(*critic),
                "history": policy.tile(self.history.shape[1]), "action": joints}
        assert len(policy) == self.obs_dim and len(teacher) == self.teacher_dim
        assert len(maps["critic"]) == self.critic_dim
        return maps

    # -- derived quantities -------------------------------------------------------------------
    def _refresh_derived(self):
        s = self.state
        self.ground = self.terrain.height_at(s.base_pos[:, 0], s.base_pos[:, 1])
        self.height = s.base_pos[:, 2] - self.ground
        self.proj_g = projected_gravity(s.base_quat)
        self.lin_body = quat_rotate_inverse(s.base_quat, s.base_lin_vel)

    def _observe(self, ids):
        s = self.state
        q = s.base_quat[ids]
        policy = np.concatenate([
            s.base_ang_vel[ids] * 0.25, self.proj_g[ids], self.commands[ids] * np.array([2.0, 2.0, 0.25]),
            (s.joint_pos[ids] - self.q0)[:, self.leg_idx], s.joint_vel[ids] * 0.05, self.action[ids]], -1)
        rel = s.base_pos[ids] - self.spawn[ids]
        rel[:, 2] = self.height[ids]
        wrench = np.concatenate([self.force[ids] / max(self.cfg.force.f_max, 1e-9),
                                 self.torque[ids] / max(self.cfg.force.t_max, 1e-9)], -1)
        critic_sees_wrench = self.cfg.assist_observed == "critic"
        teacher = np.concatenate([
            s.contact_forces[ids].reshape(len(ids), -1) * 0.01, self.height[ids, None], rel, q,
            s.base_lin_vel[ids], s.base_ang_vel[ids] * 0.25,
            np.zeros_like(wrench) if critic_sees_wrench else wrench], -1)
        yaw = yaw_of(q)
        gx, gy = _GRID
        cy, sy = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
        px = s.base_pos[ids, 0:1] + cy * gx - sy * gy
        py = s.base_pos[ids, 1:2] + sy * gx + cy * gy
        hmap = np.clip(s.base_pos[ids, 2:3] - self.terrain.height_at(px, py), -1.0, 1.5)
        lin_body = self.lin_body[ids]
        critic = np.concatenate([hmap, self.height[ids, None], lin_body] + ([wrench] if critic_sees_wrench else []), -1)
        return {"policy": policy, "teacher": teacher, "critic": critic}

    # -- assistance -----------------------------------------------------------------------------
    def _assist(self):
        n, c = self.num_envs, self.cfg
        if c.assist == "none":
            f, t = np.zeros((n, 3)), np.zeros((n, 3))
        elif c.assist == "curriculum":
            f, t = self.curriculum.wrench(self.proj_g[:, 2])
        else:
            h_cmd = self.schedule.heights[-1] if c.force_target == "final" else self.schedule.h_cmd
            f, t = assist_wrench(self.height, np.full(n, h_cmd), self.state.base_quat, self.iteration, c.force,
                                 scale=self.episode_force_scale(np.arange(n)))
        off = (self.t < self.unactuated_steps) | ~self.assist_on
        f[off] = 0.0
        t[off] = 0.0
        return f, t

    # -- step ---------------------------------------------------------------------------------
    def step(self, actions):
        c, sp, n = self.cfg, self.spec, self.num_envs
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (n, self.J):
            raise ValueError(f"actions shape {a.shape} is not valid; valid: {(n, self.J)} (num_envs, joints)")
        # clipping keeps a NaN; checked here before the task's state moves (the backend's check comes after)
        check_finite_rows("actions", a, f"finite numbers (clipped to +-{c.action_clip})")
        a = np.clip(a, -c.action_clip, c.action_clip)
        a[self.t < self.unactuated_steps] = 0.0
        self.last_last_action[:] = self.last_action
        self.last_action[:] = self.action
        self.action[:] = a
        if c.relative_actions:   # HoST: target = current q + beta * scale * a
            beta = self.curriculum.rescale if self.curriculum else 1.0
            targets = self.state.joint_pos + beta * self.scale * a
            targets[self.t < self.unactuated_steps] = self.q0
        else:
            targets = self.q0 + self.scale * a
        wheel_v = self.scale[self.wheel_idx] * a[:, self.wheel_idx]
        self.force, self.torque = self._assist()
        self.backend.step(targets, wheel_v, (self.force, self.torque), substeps=DECIMATION)
        self.state = s = self.backend.state()
        self._refresh_derived()
        self.t += 1
        # the evaluation's success rule (TaskConfig.episode_success "rose_and_held")
        track_success(self._ep_rose, self._ep_fell_after, self.height, sp.success_height, sp.fall_height)
        # lying idle: trunk on the ground and below h1, for more than idle_s
        lying = s.trunk_contact & (self.height < self.schedule.heights[0])
        self.idle = np.where(lying, self.idle + 1, 0)
        terminated = self.idle > self.idle_steps
        if c.standing_reset:   # walking warm start: a fall ends the episode at once
            terminated |= (self.t > self.unactuated_steps) & (self.height < self.schedule.heights[0])
        # a simulation that blew up (non-finite or absurd state) is ended without penalty
        blown = ~np.isfinite(self.height) | (self.height < -1.0) | (self.height > 10.0) | \
            (np.abs(s.joint_vel).max(-1) > 1e3)
        if s.sim_failed is not None:
            blown |= s.sim_failed
        if np.any(blown):
            self._fix_blown(blown)
        truncated = (self.t >= self.max_steps) & ~terminated | blown
        terminated &= ~blown
        if self.rise_bank is not None:
            self._record_rises(~blown)
        # rewards
        qacc = (s.joint_vel - self.last_qvel) / POLICY_DT
        self.last_qvel[:] = s.joint_vel
        nf = s.foot_pos.shape[1]
        feet_body = quat_rotate_inverse(np.repeat(s.base_quat, nf, 0),
                                        (s.foot_pos - s.base_pos[:, None]).reshape(-1, 3)).reshape(n, nf, 3)
        fz = s.contact_forces[:, :, 2]
        stage_arr = np.full(n, self.stage)
        x = RewardInputs(
            lin_vel_body=self.lin_body, ang_vel_body=s.base_ang_vel,
            commands=self.commands, proj_gravity=self.proj_g, torque=s.joint_torque, joint_acc=qacc,
            joint_vel=s.joint_vel, joint_pos_leg_err=(s.joint_pos - self.q0)[:, self.leg_idx],
            action=self.action, last_action=self.last_action, last_last_action=self.last_last_action,
            height=self.height, h_cmd=np.full(n, self.schedule.h_cmd), h_floor=np.full(n, self.schedule.heights[0]),
            terminated=terminated,
            feet_y_body=feet_body[:, :2, 1], leg_left=s.joint_pos[:, self.left_idx],
            leg_right_mirrored=s.joint_pos[:, self.right_idx] * self.mirror,
            feet_contact=np.linalg.norm(s.contact_forces, axis=-1) > CONTACT_THRESHOLD,
            feet_force_z=fz.sum(-1), weight=self.weight)
        reward, terms = self.rewards.compute(x, stage_arr, self.pose_idx)
        costs = assist_costs(self.force, self.torque, c.force)
        h1, h2 = self.schedule.heights[0], self.schedule.heights[1]
        # stage statistics over actuated env-steps only: the unactuated windows (synchronized
        # at the start of training) would otherwise dilute the force gate
        act = (self.t > self.unactuated_steps) & ~self.rise_start   # rise starts say nothing of the rise
        self._stats += (np.sum(act & (self.height > h1)), np.sum(act & (self.height > h2)),
                        np.linalg.norm(self.force[act], axis=-1).sum(), np.sum(act))
        helped = act & self.assist_on
        self._stats_helped += (np.sum(helped & (self.height > h2)), np.sum(helped))
        # observations of every env at the state reached (final obs for done envs)
        obs = self._observe(np.arange(n))
        done = terminated | truncated
        info = {"terms": terms, "costs": costs, "stage": self.stage, "height": self.height.copy(),
                "sim_failed": blown,
                "force": self.force.copy(), "torque": self.torque.copy()}
        done_ids = np.flatnonzero(done)
        if len(done_ids):
            info["final_obs"] = {k: v[done_ids].copy() for k, v in obs.items()}
            final_hist = np.concatenate([self.history[done_ids, 1:], obs["policy"][done_ids, None]], 1)
            info["final_obs"]["history"] = final_hist.reshape(len(done_ids), -1)
            info["final_ids"] = done_ids
            info["final_height"] = self.height[done_ids].copy()
            # what a learner needs to pick episodes to imitate: each one's help level at its end
            # and whether it was one of the first (staggered, cut-short) episodes
            info["final_assist_scale"] = self.episode_force_scale(done_ids)
            info["final_first_episode"] = self.in_first_episode[done_ids].copy()
            rise = info["final_rise_start"] = self.rise_start[done_ids].copy()
            # by TaskConfig.episode_success's rule: the statistics here and the learner's
            # choice of episodes to imitate read the same successes
            ok = info["final_success"] = self.episode_succeeded(done_ids, info["final_height"])
            if not c.standing_reset:
                if np.any(~rise):   # the pose curriculum and the statistics are of rises from lying
                    self._track_poses(done_ids[~rise], ok[~rise])
                helped = self.assist_on[done_ids]   # episodes that had assistance (never a rise start)
                off = ~helped & ~rise
                self._ep_stats_off += (off.sum(), (off & ok).sum())
                self._ep_stats_rise += (rise.sum(), (rise & ok).sum())
                if np.any(rise):
                    self.rise_bank.record_outcome(self.rise_bin[done_ids[rise]], ok[rise])
                np.add.at(self._ep_stats_pose, self.pose_idx[done_ids[helped]],
                          np.stack([np.ones(int(helped.sum())), ok[helped]], -1))
            info["final_pose"] = self.pose_idx[done_ids].copy()
            if self.curriculum is not None:
                self.curriculum.on_reset(self.height[done_ids])
            self._reset(done_ids)
            st = self.backend.state()
            # refresh the reset rows of the cached state
            for f in ("base_pos", "base_quat", "base_lin_vel", "base_ang_vel", "joint_pos", "joint_vel",
                      "joint_torque", "contact_forces", "trunk_contact", "foot_pos", "sim_failed"):
                if getattr(st, f) is not None:
                    getattr(self.state, f)[done_ids] = getattr(st, f)[done_ids]
            self._refresh_derived()
            fresh = self._observe(done_ids)
            for k in obs:
                obs[k][done_ids] = fresh[k]
        self.history[:, :-1] = self.history[:, 1:]
        self.history[:, -1] = obs["policy"]
        obs["history"] = self.history.reshape(n, -1).copy()
        self.obs = obs
        return obs, reward, terminated, truncated, info

    def _fix_blown(self, blown):
        """Replace non-finite state rows so rewards and observations stay finite; the env is
        reset at the end of this step (reported as a time-out)."""
        s = self.state
        self.sim_failures += int(blown.sum())
        for f in ("base_pos", "base_lin_vel", "base_ang_vel", "joint_pos", "joint_vel", "joint_torque",
                  "contact_forces", "foot_pos"):
            v = getattr(s, f)
            v[blown] = 0.0
        s.base_quat[blown] = (1.0, 0.0, 0.0, 0.0)
        self._refresh_derived()

    # -- training hooks -----------------------------------------------------------------------
    @property
    def force_scale(self) -> float:
        """The time factor s of Eq. 4 in force (0 when the assist is not force guidance)."""
        if self.cfg.assist != "guidance":
            return 0.0
        if self.pose_adaptive is not None:   # one per pose: their mean (each is logged too)
            return float(np.mean(self.pose_scales))
        if self.adaptive is not None:
            return self.adaptive.scale
        return time_factor(self.iteration, self.cfg.force.t_tag)

    @property
    def pose_scales(self):
        """s per pose (POSES order): the per-pose schedules', or the one s for every pose."""
        if self.pose_adaptive is not None and self.cfg.assist == "guidance":
            return np.array([a.scale for a in self.pose_adaptive])
        return np.full(len(POSES), self.force_scale)

    def episode_force_scale(self, ids):
        """Each env's own time factor: s (its pose's, with assist_per_pose), less the assist
        spread's max(0, s - spread v); 0 for unassisted (dropout) episodes."""
        s = self.pose_scales[self.pose_idx[ids]]
        if self.cfg.assist_spread > 0:
            s = np.maximum(0.0, s - self.cfg.assist_spread * self.assist_offset[ids])
        return np.where(self.assist_on[ids], s, 0.0)

    def _split_scale(self):
        """TaskConfig.assist_split_below: from the one s to one per pose, each a copy of it (its
        s, smoothed statistic, lowest s and so its give-back cap), run as assist_per_pose on."""
        state = self.adaptive.state_dict()
        self.pose_adaptive = []
        for _ in POSES:
            a = AdaptiveScale(self.cfg.force)
            a.load_state_dict(state)
            self.pose_adaptive.append(a)

    def end_rollout(self, iteration: int | None = None) -> dict:
        """Called by the learner after each rollout: stage decision and rollout statistics."""
        c = self.cfg
        ep_stats = self._ep_stats_pose.sum(0)   # all poses: finished assisted episodes, of those standing
        s1, s2, fsum, cnt = self._stats
        cnt = max(cnt, 1)
        stats = {"frac_above_h1": s1 / cnt, "frac_above_h2": s2 / cnt, "mean_force": fsum / cnt}
        hs, hc = self._stats_helped   # NaN when no assisted env-step was actuated (the CSV keeps the column)
        stats["assisted_frac_above_h2"] = float(hs / hc) if hc > 0 else float("nan")
        if self._stats[3] > 0:   # a rollout entirely inside the unactuated window says nothing
            self.schedule.update(stats["frac_above_h1"], stats["frac_above_h2"], stats["mean_force"])
            # the first episodes (all started lying at once, cut short by stagger_start) say
            # nothing about the policy: hold s until every env has begun a fresh episode
            if self.pose_adaptive is not None and not self.in_first_episode.any():
                # each pose's s by the band on its own assisted episodes, smoothed in proportion
                # to their share, so each average spans as many episodes as the one schedule's:
                # on a quarter of the episodes with the full smoothing the band acts as a target
                # of 0.4 (help given back 2.7x as often at a success of 0.35, simulated) and that
                # run's help came off more slowly (s 0.47 at 800 iterations against 0.30)
                total = self._ep_stats_pose[:, 0].sum()
                for a, (count, ok) in zip(self.pose_adaptive, self._ep_stats_pose):
                    if count > 0:
                        a.update(ok / count, weight=count / total)
            elif self.adaptive is not None and not self.in_first_episode.any():
                if c.force.adapt_statistic == "frac_above_h2":
                    self.adaptive.update(stats["frac_above_h2"])
                elif c.force.adapt_statistic == "assisted_frac_above_h2":
                    if self._stats_helped[1] > 0:
                        self.adaptive.update(stats["assisted_frac_above_h2"])
                elif ep_stats[0] > 0:     # fraction of assisted episodes that succeeded
                    self.adaptive.update(ep_stats[1] / ep_stats[0])
                if (c.assist_split_below is not None
                        and self.adaptive.scale <= c.assist_split_below + 1e-9):
                    self._split_scale()
        if ep_stats[0] > 0:
            stats["assisted_episode_success"] = float(ep_stats[1] / ep_stats[0])
        if self._ep_stats_off[0] > 0:   # the training policy's unassisted success (assist dropout)
            stats["unassisted_episode_success"] = float(self._ep_stats_off[1] / self._ep_stats_off[0])
        if self._ep_stats_rise[0] > 0:   # episodes that began from a recorded rise state
            stats["rise_start_episode_success"] = float(self._ep_stats_rise[1] / self._ep_stats_rise[0])
        if self.rise_bank is not None:
            stats["rise_bank/states"] = self.rise_bank.size
            stats["rise_bank/rises"] = self.rise_bank.rises
            # decayed success of rise starts by start height (the frontier draw's p per bin)
            edges = self.rise_bank.bin_edges
            stats.update({f"rise_start_success/h{edges[b]:.2f}": float(p)
                          for b, p in enumerate(self.rise_bank.bin_success())})
        self._ep_stats_off[:] = 0.0
        self._ep_stats_pose[:] = 0.0
        self._ep_stats_rise[:] = 0.0
        if self.pose_adaptive is not None or c.assist_split_below is not None:
            # with the split, from the start: the CSV's columns then do not change mid-run
            stats.update({f"force_scale/{p}": float(v) for p, v in zip(POSES, self.pose_scales)})
        stats["stage"] = self.stage
        stats.update({f"pose_success/{p}": float(v) for p, v in zip(POSES, self.pose_success)})
        self._stats[:] = 0.0
        self._stats_helped[:] = 0.0
        if iteration is not None:
            self.iteration = iteration
        return stats

    _BUFFERS = ("t", "idle", "action", "last_action", "last_last_action", "last_qvel", "commands",
                "force", "torque", "history", "_stats", "pose_idx", "pose_success", "assist_on",
                "assist_offset", "_ep_stats_off", "in_first_episode", "_stats_helped",
                "_ep_stats_pose", "rise_start", "_rise_reached", "_ep_stats_rise", "rise_bin",
                "_ep_rose", "_ep_fell_after")

    def full_state(self) -> dict:
        """The whole simulation + task state (for exact resume), numpy arrays as torch tensors."""
        import torch
        if not hasattr(self.backend, "full_state"):
            return {}
        T = lambda x: torch.from_numpy(np.ascontiguousarray(x))  # noqa: E731
        tree = lambda d: {k: (tree(v) if isinstance(v, dict) else T(v)) for k, v in d.items()}  # noqa: E731
        st = self.state
        return {"backend": tree(self.backend.full_state()),
                "buffers": {k: T(getattr(self, k)) for k in self._BUFFERS},
                **({"rise_bank": {k: T(getattr(self.rise_bank, k)) for k in RiseStateBank.BUFFERS}}
                   if self.rise_bank is not None else {}),
                "obs": tree(self.obs),
                "state": {f: T(getattr(st, f)) for f in st.__dataclass_fields__ if getattr(st, f) is not None},
                "rng": self.rng.bit_generator.state}

    def load_full_state(self, d):
        if not d:
            return
        from backends.base import RobotState
        untree = lambda x: {k: (untree(v) if isinstance(v, dict) else v.numpy().copy()) for k, v in x.items()}  # noqa: E731
        self.backend.load_full_state(untree(d["backend"]))
        for k, v in d["buffers"].items():
            if k in self._BUFFERS:   # a buffer now derived (earlier runs' "_ep_stats") is skipped
                getattr(self, k)[...] = v.numpy()
        if self.rise_bank is not None and "rise_bank" in d:
            for k, v in d["rise_bank"].items():
                getattr(self.rise_bank, k)[...] = v.numpy()
        self.obs = untree(d["obs"])
        self.state = RobotState(**untree(d["state"]))
        self._refresh_derived()
        self.rng.bit_generator.state = d["rng"]

    def state_dict(self):
        d = {"schedule": self.schedule.state_dict(), "iteration": self.iteration}
        if self.curriculum is not None:
            d["curriculum"] = self.curriculum.state_dict()
        if self.adaptive is not None:
            d["adaptive"] = self.adaptive.state_dict()
        if self.pose_adaptive is not None:
            d["pose_adaptive"] = [a.state_dict() for a in self.pose_adaptive]
        return d

    def load_state_dict(self, d):
        self.schedule.load_state_dict(d["schedule"])
        self.iteration = int(d["iteration"])
        if self.curriculum is not None and "curriculum" in d:
            self.curriculum.load_state_dict(d["curriculum"])
        if self.adaptive is not None and "adaptive" in d:
            self.adaptive.load_state_dict(d["adaptive"])
        if self.cfg.assist_split_below is not None:   # split already, or not yet
            self.pose_adaptive = [AdaptiveScale(self.cfg.force) for _ in POSES] if "pose_adaptive" in d else None
        if self.pose_adaptive is not None and "pose_adaptive" in d:
            for a, sd in zip(self.pose_adaptive, d["pose_adaptive"]):
                a.load_state_dict(sd)

