"""The fall-recovery task, vectorized over a backend: policy 50 Hz, physics 200 Hz.

The paper's task in one module: resets, the step, observations, Table II's rewards, the costs,
the episode ends and Eq. 4 applied (its tables below take a seventh of it); the training
curricula live in `curricula.py`, the exact-resume state in `task_state.py`.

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
| stood_reward_stage | an episode's reward stage once it has stood (risen above h_succ, not   |
|                  | fallen below h_fall since); None = the rollout's stage for every env     |
| stage_heights    | h1, h2, h3 (m) in place of the robot's: each stage's target and the 2/3  |
|                  | rule's thresholds (StageSchedule)                                        |
| reward_weights   | (term, w0, w1, w2) rows in place of Table II's (None = off in a stage),  |
|                  | or weighing a term outside it (rewards.EXTRA_TERMS)                       |
| reward_poses     | (term, poses) rows: the term counts only in episodes from those poses    |
"""
from __future__ import annotations

import numpy as np

import backends
import robots
from backends.base import check_finite_rows

from backends.terrain import Terrain
from robots.spec import urdf_joint_limits, urdf_roll_axis_joints

from . import task_state
from .config import GROUND_FRICTION, GROUND_RESTITUTION, POSES, TaskConfig
from .curricula import EpisodeStatistics, HelpSchedule, PoseCurriculum, RiseStarts
from .force import ForceCurriculum, assist_costs, assist_wrench
from .metrics import track_success
from .rewards import TABLE_II, RewardInputs, RewardTable, StageSchedule
from .rotations import projected_gravity, quat_from_euler, quat_rotate_inverse, yaw_of
from .symmetry import joint_mirror, observation_maps

POLICY_DT = 0.02
DECIMATION = 4
POSE_EULER = {"front": (0.0, np.pi / 2), "back": (0.0, -np.pi / 2),
              "left": (-np.pi / 2, 0.0), "right": (np.pi / 2, 0.0)}   # (roll, pitch)
GRID_X = np.linspace(-0.8, 0.8, 17)
GRID_Y = np.linspace(-0.5, 0.5, 11)
CONTACT_THRESHOLD = 1.0  # N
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


def randomization(rng, cfg: TaskConfig, k: int) -> dict:
    """The paper's DR table drawn for k resetting envs (in this order: the draws are part of the
    task's random stream), as the backends' `randomize` parameters."""
    dr = cfg.dr
    return {"friction": contact_friction(rng.uniform(*dr.friction, k), cfg.friction_combine),
            "restitution": contact_restitution(rng.uniform(*dr.restitution, k), cfg.restitution_combine),
            "base_mass_offset": rng.uniform(*dr.base_mass, k),
            "base_com_offset": np.stack([rng.uniform(*dr.com_x, k), rng.uniform(*dr.com_y, k),
                                         rng.uniform(*dr.com_z, k)], -1),
            "kp_scale": rng.uniform(*dr.kp_kd_scale, k), "kd_scale": rng.uniform(*dr.kp_kd_scale, k),
            "motor_strength": rng.uniform(*dr.motor_strength, k)}


def contact_restitution(robot_e, combine="average"):
    """Contact restitution for the DR table's robot restitution (PyBullet multiplies it with a
    1.0 ground, i.e. applies it as is; MuJoCo maps it onto the contact damping ratio); the
    paper's ground restitution is legged_gym's 0.0."""
    return _combine_with_ground(robot_e, GROUND_RESTITUTION, combine)


def observe(task, ids) -> dict:
    """The observation groups of envs `ids` (tables in the module docstring) at the task's state."""
    s = task.state
    q = s.base_quat[ids]
    policy = np.concatenate([
        s.base_ang_vel[ids] * 0.25, task.proj_g[ids], task.commands[ids] * np.array([2.0, 2.0, 0.25]),
        (s.joint_pos[ids] - task.q0)[:, task.leg_idx], s.joint_vel[ids] * 0.05, task.action[ids]], -1)
    rel = s.base_pos[ids] - task.spawn[ids]
    rel[:, 2] = task.height[ids]
    wrench = np.concatenate([task.force[ids] / max(task.cfg.force.f_max, 1e-9),
                             task.torque[ids] / max(task.cfg.force.t_max, 1e-9)], -1)
    critic_sees_wrench = task.cfg.assist_observed == "critic"
    teacher = np.concatenate([
        s.contact_forces[ids].reshape(len(ids), -1) * 0.01, task.height[ids, None], rel, q,
        s.base_lin_vel[ids], s.base_ang_vel[ids] * 0.25,
        np.zeros_like(wrench) if critic_sees_wrench else wrench], -1)
    yaw = yaw_of(q)
    gx, gy = _GRID
    cy, sy = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    px = s.base_pos[ids, 0:1] + cy * gx - sy * gy
    py = s.base_pos[ids, 1:2] + sy * gx + cy * gy
    hmap = np.clip(s.base_pos[ids, 2:3] - task.terrain.height_at(px, py), -1.0, 1.5)
    lin_body = task.lin_body[ids]
    critic = np.concatenate([hmap, task.height[ids, None], lin_body] + ([wrench] if critic_sees_wrench else []), -1)
    return {"policy": policy, "teacher": teacher, "critic": critic}


def zero_rows(state, rows):
    """A state's rows at rest at the origin, upright (for envs whose simulation blew up)."""
    for f in ("base_pos", "base_lin_vel", "base_ang_vel", "joint_pos", "joint_vel", "joint_torque",
              "contact_forces", "foot_pos"):
        getattr(state, f)[rows] = 0.0
    state.base_quat[rows] = (1.0, 0.0, 0.0, 0.0)


def reward_inputs(task, terminated, qacc) -> RewardInputs:
    """What Table II's terms read (rewards.py) at the task's state after a step."""
    s, n = task.state, task.num_envs
    nf = s.foot_pos.shape[1]
    feet_body = quat_rotate_inverse(np.repeat(s.base_quat, nf, 0),
                                    (s.foot_pos - s.base_pos[:, None]).reshape(-1, 3)).reshape(n, nf, 3)
    return RewardInputs(
        lin_vel_body=task.lin_body, ang_vel_body=s.base_ang_vel,
        commands=task.commands, proj_gravity=task.proj_g, torque=s.joint_torque, joint_acc=qacc,
        joint_vel=s.joint_vel, joint_pos_leg_err=(s.joint_pos - task.q0)[:, task.leg_idx],
        action=task.action, last_action=task.last_action, last_last_action=task.last_last_action,
        height=task.height, h_cmd=np.full(n, task.schedule.h_cmd), h_floor=np.full(n, task.schedule.heights[0]),
        terminated=terminated,
        feet_y_body=feet_body[:, :2, 1], leg_left=s.joint_pos[:, task.left_idx],
        leg_right_mirrored=s.joint_pos[:, task.right_idx] * task.mirror,
        feet_contact=np.linalg.norm(s.contact_forces, axis=-1) > CONTACT_THRESHOLD,
        feet_force_z=s.contact_forces[:, :, 2].sum(-1), weight=task.weight)


FINAL_STATE_FIELDS = ("joint_pos", "joint_vel", "joint_torque", "foot_pos")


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
        self.J = self.action_dim = sp.num_joints
        dims = observation_dims(sp, cfg)
        self.obs_dim, self.teacher_dim, self.critic_dim = dims["policy"], dims["teacher"], dims["critic"]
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
        self.joint_mirror = joint_mirror(sp.joint_names, urdf_roll_axis_joints(sp))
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
        self.curriculum = ForceCurriculum(cfg.curriculum, n) if cfg.assist == "curriculum" else None
        self.iteration = 0
        self.help = HelpSchedule(cfg)
        self.poses = PoseCurriculum(cfg)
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
        self.pose_idx = np.zeros(n, dtype=np.int64)
        self.assist_on = np.ones(n, dtype=bool)
        self.assist_offset = np.zeros(n)       # per-episode v of assist_spread: s_env = max(0, s - spread v)
        self.in_first_episode = np.ones(n, dtype=bool)
        # the evaluation's success rule per running episode (TaskConfig.episode_success
        # "rose_and_held"): base rose above h_succ, and fell below h_fall after that
        self._ep_rose = np.zeros(n, dtype=bool)
        self._ep_fell_after = np.zeros(n, dtype=bool)
        self.rises = RiseStarts(cfg, n, self.J, self.max_steps, sp.success_height, self.joint_mirror)
        self.episodes = EpisodeStatistics()
        self._stats, self._stats_helped = self.episodes.steps, self.episodes.helped
        self._ep_stats_pose, self._ep_stats_off = self.episodes.pose, self.episodes.off
        self._ep_stats_off_pose = self.episodes.off_pose
        # the curricula's buffers under the task's names (the same arrays; checkpoints use them)
        self.pose_success, self.rise_bank = self.poses.success, self.rises.bank
        self.rise_start, self.rise_bin = self.rises.start, self.rises.bin
        self._rise_reached, self._ep_stats_rise = self.rises.reached, self.rises.ep_stats
        self.state = None
        self.reset_all()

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

    @property
    def stood(self) -> np.ndarray:
        """Per env (N,): this episode has risen above h_succ and not dropped below h_fall since
        (the evaluation's success rule, so far)."""
        return self._ep_rose & ~self._ep_fell_after

    def reward_stages(self) -> np.ndarray:
        """Each env's reward stage (N,): the rollout's (StageSchedule), or, where an episode has
        stood (TaskConfig.stood_reward_stage), the later of it and that stage."""
        stages = np.full(self.num_envs, self.stage)
        later = self.cfg.stood_reward_stage
        if later is not None and later > self.stage:
            stages[self.stood] = later
        return stages

    def episode_succeeded(self, ids, final_height):
        """Which finished episodes `ids` count as successes (TaskConfig.episode_success): the base
        above h_succ at the end, or the evaluation's rule (rose above h_succ, never below h_fall
        afterwards). Call before the envs are reset."""
        if self.cfg.episode_success == "rose_and_held":
            return self.stood[ids]
        return final_height > self.spec.success_height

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
            poses = self.poses.sample(ids, self.rng)
            self.pose_idx[ids] = [POSES.index(p) for p in poses]
            base = np.array([POSE_EULER[p] for p in poses])
            roll, pitch = base[:, 0] + noise[:, 0], base[:, 1] + noise[:, 1]
            z = self.spec.lying_height_max + 0.05
            joints = self.q0 * r.uniform(*dr.joint_scale, size=(k, self.J))
            joints = np.clip(joints, *urdf_joint_limits(self.spec))
        yaw = noise[:, 2]
        quat = quat_from_euler(roll, pitch, yaw)
        pos = self.spawn[ids].copy()
        pos[:, 2] += z
        vel = r.uniform(-dr.base_vel, dr.base_vel, size=(k, 2, 3)) * (not c.standing_reset)
        self.backend.reset(ids, pos, quat, joints, vel[:, 0], vel[:, 1], np.zeros((k, self.J)))
        # one randomize call per reset: the DR draws (in their order) and the motor headroom
        params = randomization(r, c, k) if c.randomize else {}
        self.t[ids] = 0
        self.idle[ids] = 0
        self.in_first_episode[ids] = False    # reset_all sets it again for the initial episodes
        # assist dropout: a fraction of the training episodes get no assistance at all, so the
        # unassisted rise is practised (and rewarded) all along, not only once s reaches 0
        self.assist_on[ids] = self.rng.random(k) >= c.assist_dropout if c.assist_dropout > 0 else True
        # assist spread: the episodes span the levels between s - spread and s, so the ones just
        # below the level the policy still needs are always there to learn from
        self.assist_offset[ids] = self.rng.random(k) if c.assist_spread > 0 else 0.0
        self._ep_rose[ids] = False
        self._ep_fell_after[ids] = False
        self.rises.reset(self, ids)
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

    def mirror_maps(self) -> dict:
        """The left-right mirror of each observation group and of the action as signed
        permutations (`symmetry.observation_maps`; slot layouts in this module's docstring)."""
        maps = observation_maps(self.spec, self.joint_mirror, self.leg_idx, (len(GRID_X), len(GRID_Y)),
                                self.cfg.assist_observed == "critic", self.history.shape[1])
        assert (len(maps["policy"]), len(maps["teacher"]), len(maps["critic"])) == \
            (self.obs_dim, self.teacher_dim, self.critic_dim)
        return maps

    # -- derived quantities -------------------------------------------------------------------
    def _refresh_derived(self):
        s = self.state
        self.ground = self.terrain.height_at(s.base_pos[:, 0], s.base_pos[:, 1])
        self.height = s.base_pos[:, 2] - self.ground
        self.proj_g = projected_gravity(s.base_quat)
        self.lin_body = quat_rotate_inverse(s.base_quat, s.base_lin_vel)

    def _observe(self, ids):
        return observe(self, ids)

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
            beta = self.curriculum.rescale[:, None] if self.curriculum else 1.0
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
        self.rises.record(self, ~blown)
        # rewards
        qacc = (s.joint_vel - self.last_qvel) / POLICY_DT
        self.last_qvel[:] = s.joint_vel
        reward, terms = self.rewards.compute(reward_inputs(self, terminated, qacc), self.reward_stages(),
                                             self.pose_idx)
        costs = assist_costs(self.force, self.torque, c.force)
        h1, h2 = self.schedule.heights[0], self.schedule.heights[1]
        # stage statistics over actuated env-steps only: the unactuated windows (synchronized
        # at the start of training) would otherwise dilute the force gate
        act = (self.t > self.unactuated_steps) & ~self.rise_start   # rise starts say nothing of the rise
        self.episodes.step(act, self.height, self.force, self.assist_on, h1, h2)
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
            # the state the finished episodes ended in (the reset below replaces it): what the
            # evaluation's motion metrics need for their last step
            info["final_state"] = {f: getattr(s, f)[done_ids].copy() for f in FINAL_STATE_FIELDS}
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
                    self.poses.episode_end(self.pose_idx[done_ids[~rise]], ok[~rise])
                # assisted episodes are never rise starts
                self.episodes.episode_end(self.pose_idx[done_ids], self.assist_on[done_ids], rise, ok)
                self.rises.episode_end(done_ids, rise, ok)
            info["final_pose"] = self.pose_idx[done_ids].copy()
            if self.curriculum is not None:
                self.curriculum.on_reset(done_ids, self.height[done_ids])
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
        """Blown-up envs: counted, their state rows zeroed (rewards and observations stay
        finite); they are reset at the end of this step (reported as a time-out)."""
        self.sim_failures += int(blown.sum())
        zero_rows(self.state, blown)
        self._refresh_derived()

    # -- training hooks -----------------------------------------------------------------------
    @property
    def force_scale(self) -> float:
        """The time factor s of Eq. 4 in force (0 when the assist is not force guidance)."""
        return self.help.scale(self.iteration)

    @property
    def pose_scales(self):
        return self.help.pose_scales(self.iteration)

    def episode_force_scale(self, ids):
        """Each env's own time factor (HelpSchedule.episode_scale: its pose's s, the spread, dropout)."""
        return self.help.episode_scale(self.iteration, self.pose_idx[ids], self.assist_on[ids], self.assist_offset[ids])

    def end_rollout(self, iteration: int | None = None) -> dict:
        """Called by the learner after each rollout: stage decision and rollout statistics."""
        stats = self.episodes.summary()
        if self._stats[3] > 0:   # a rollout entirely inside the unactuated window says nothing
            self.schedule.update(stats["frac_above_h1"], stats["frac_above_h2"], stats["mean_force"])
            self.help.end_rollout(stats, self._ep_stats_pose, self._stats_helped[1], self.in_first_episode.any())
        stats.update(self.episodes.episode_summary())
        stats.update(self.rises.end_rollout())
        stats.update(self.help.columns(self.iteration))
        stats["stage"] = self.stage
        stats.update({f"pose_success/{p}": float(v) for p, v in zip(POSES, self.pose_success)})
        self.episodes.clear()
        if iteration is not None:
            self.iteration = iteration
        return stats

    def full_state(self) -> dict:
        """The whole simulation + task state, for an exact resume (task_state.py)."""
        return task_state.full_state(self)

    def load_full_state(self, d):
        task_state.load_full_state(self, d)

    def state_dict(self):
        d = {"schedule": self.schedule.state_dict(), "iteration": self.iteration, **self.help.state_dict()}
        if self.curriculum is not None:
            d["curriculum"] = self.curriculum.state_dict()
        return d

    def load_state_dict(self, d):
        self.schedule.load_state_dict(d["schedule"])
        self.iteration = int(d["iteration"])
        if self.curriculum is not None and "curriculum" in d:
            self.curriculum.load_state_dict(d["curriculum"])
        self.help.load_state_dict(d)

