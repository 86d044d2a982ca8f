"""Typed, validated task configuration."""
from __future__ import annotations

import numbers
from dataclasses import MISSING, dataclass, field, fields

from backends import BACKENDS
from robots import ROBOTS, TASK_BACKENDS

from .force import ForceCurriculumConfig, ForceGuidanceConfig
from .rewards import TERMS
from .rise_starts import RISE_START_DRAWS
from backends.terrain import TERRAIN_NAMES, terrain_types

POSES = ("front", "back", "left", "right")
MIRROR_POSES = ("front", "back", "right", "left")   # each pose's mirror image (y -> -y)
CONTACT_COMBINE = ("average", "robot")   # how a DR sample of the robot's reaches the contact
FRICTION_COMBINE = RESTITUTION_COMBINE = CONTACT_COMBINE
GROUND_FRICTION = 1.0   # legged_gym's terrain static friction (the paper's IsaacGym setup)
GROUND_RESTITUTION = 0.0   # legged_gym's terrain restitution
ASSIST_MODES = ("guidance", "curriculum", "none")
ASSIST_OBSERVERS = ("teacher", "critic")   # who sees the applied assist wrench
# when a training episode counts as a success (TaskConfig.episode_success)
EPISODE_SUCCESS_RULES = ("end_height", "rose_and_held")


def training_only(default):
    """A TaskConfig field that only training uses: the evaluation protocol (evaluate.eval_config)
    sets it back to its default, whatever the policy was trained with."""
    return field(default=default, metadata={"training_only": True})


def training_only_fields(cls=None) -> dict:
    """{name: default} of the TaskConfig fields marked training_only."""
    cls = cls or TaskConfig
    out = {}
    for f in fields(cls):
        if f.metadata.get("training_only"):
            out[f.name] = f.default if f.default is not MISSING else f.default_factory()
    return out


@dataclass(frozen=True)
class DomainRandomization:
    """The paper's DR table (applied at reset)."""
    base_mass: tuple[float, float] = (-0.1, 1.2)       # kg added
    com_x: tuple[float, float] = (-0.02, 0.02)         # m
    com_y: tuple[float, float] = (-0.01, 0.01)
    com_z: tuple[float, float] = (-0.02, 0.02)
    friction: tuple[float, float] = (0.1, 1.7)
    restitution: tuple[float, float] = (0.3, 1.0)
    kp_kd_scale: tuple[float, float] = (0.95, 1.05)
    motor_strength: tuple[float, float] = (0.85, 1.05)
    joint_scale: tuple[float, float] = (0.5, 1.5)      # x default joint angle
    euler_noise: float = 0.3                            # rad, U(-0.3, 0.3)
    base_vel: float = 0.5                               # U(-0.5, 0.5) m/s and rad/s

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, tuple):
                if not (len(v) == 2 and v[0] <= v[1]):
                    raise ValueError(f"DomainRandomization.{f.name} = {v!r} must be a range (low, high) "
                                     "with low <= high")
            elif not v >= 0:
                raise ValueError(f"DomainRandomization.{f.name} = {v!r} must be >= 0 (a half-width)")
        for name in ("friction", "restitution", "kp_kd_scale", "motor_strength", "joint_scale"):
            if getattr(self, name)[0] < 0:
                raise ValueError(f"DomainRandomization.{name} = {getattr(self, name)!r} must not go below 0")


@dataclass(frozen=True)
class TaskConfig:
    robot: str = "wheeled_biped"
    backend: str = "mujoco"
    terrain: str = "flat"
    num_envs: int = 64
    seed: int = 0
    episode_s: float = 20.0
    unactuated_s: float = 0.6
    idle_s: float = training_only(10.0)
    pose: str | None = None              # None: uniform over POSES; "front+back": over those
    student_fraction: float = 0.25       # last quarter of the envs are students
    randomize: bool = True
    assist: str = "guidance"             # guidance (Eq. 4) | curriculum (HoST) | none
    force: ForceGuidanceConfig = field(default_factory=ForceGuidanceConfig)
    curriculum: ForceCurriculumConfig = field(default_factory=ForceCurriculumConfig)
    single_stage: int | None = None      # `no_swr`: only r^w (stage 2)
    allow_stage_regression: bool = False
    force_target: str = "final"          # h_cmd of Eq. 4: "final" (h3 always, as the authors' release)
                                         # or "stage" (the current stage's target, the paper's text)
    force_gate_mg: float = 0.35          # stage 1 -> 2 needs mean force < 0.35 m g
    force_gate_mg_stage1: float = float("inf")  # optional force gate on stage 0 -> 1 (m g units)
    relative_actions: bool = False       # HoST: target = q + beta * scale * a
    action_clip: float = 4.0
    history: int = 5
    commands: bool = True                # sample velocity commands in the walking stage
    max_lin_cmd: float = 0.8
    max_yaw_cmd: float = 0.5
    standing_reset: bool = False         # `walk_pretrain`: start standing
    fixed_command: tuple[float, float, float] | None = None  # eval: e.g. (0.8, 0, 0)
    terrain_levels: int = 4
    balanced_poses: bool = False         # eval: env i always starts in POSES[i % 4]
    spawn_type: str | None = None        # eval: spawn only on tiles of this terrain type
    stagger_start: bool = training_only(False)          # training: first episodes start at a random time step
    initial_stage: int = 0               # stage the schedule starts in (continuing from weights)
    # the reward stage of an episode once it has stood (risen above h_succ, not fallen below
    # h_fall since), whatever the rollout's stage; None = the rollout's stage for every env (the
    # paper). Why: with the recipe's stage_heights the 1 -> 2 rule never passes (h2 0.70 m is
    # above the 0.66-0.68 m the robot stands at), so r^w, the stage that teaches standing still,
    # never comes and the policies spin once up (docs/notebook/default_recipe.md)
    stood_reward_stage: int | None = training_only(None)
    # the stage heights h1, h2, h3 (m): each stage's target h_cmd and the 2/3 rule's thresholds
    # (StageSchedule); None = the robot's (RobotSpec.stage_heights). Why: the wheeled biped's
    # h2 = 0.60 m lies below its 0.65 m success height, and stage 1's height kernel is wide there
    # (0.99 of its top at 0.56 m), so stands settled below the success height and stage 2 never
    # came (docs/notebook/sixty_minute_attempts.md, 25th session)
    stage_heights: tuple[float, float, float] | None = training_only(None)
    # Table II rows replaced: (term, w0, w1, w2), w_p the term's weight in stage p, None = off
    # in that stage. Why: stage 1 (r^s) has no wheel_force term, and every run that started in
    # stage 1 learned the rises from the back and the sides but never the one from the front,
    # which every stage-0 run (wheel_force 4.0) learned first (docs/notebook/sixty_minute_attempts.md)
    reward_weights: tuple[tuple[str, float | None, float | None, float | None], ...] = training_only(())
    # (term, poses): the term counts only in episodes that started from one of these fallen
    # poses (0 elsewhere). Why: stage 0's pull off the ground in stage 1 brought back the front
    # pose's assisted success and cost the back's (docs/notebook/sixty_minute_attempts.md)
    reward_poses: tuple[tuple[str, tuple[str, ...]], ...] = training_only(())
    pose_curriculum: bool = training_only(False)        # training: sample the poses the policy still fails more often
    assist_dropout: float = training_only(0.0)          # training: fraction of episodes without any assistance
    # training: each assisted episode gets its own time factor max(0, s - assist_spread * v),
    # v ~ U(0, 1), in place of s of Eq. 4, so the population spans the levels just below s
    assist_spread: float = training_only(0.0)
    # training: one adaptive time factor s per fallen pose (each lowered or raised by the band
    # on that pose's assisted episodes), so a pose the policy already rises from unaided loses
    # its help without waiting for the hardest one; needs the adaptive schedule on episode_success
    assist_per_pose: bool = training_only(False)
    # training: one s for all poses until it first falls to or below this, then one per pose,
    # each starting from the one s's state (its value, smoothed statistic and give-back cap) and
    # run as assist_per_pose from then on. Why: with one s the three poses the policy rises from
    # first take the help away from the fourth. On the AVX2 machines' seed-12 course the front
    # pose's smoothed training success was 0.06-0.31 at s 0.13-0.33 (iterations 900-1,200); when
    # the other three reached 83-91 %, s fell from 0.13 to 0.04 within 25 iterations, and the
    # front's success went to 0 and stayed there to 2,500. Split at 0.2 (iteration 1,095) the
    # front kept s 0.2-0.28, rose at ~1,300, and the run met the 60-minute bar (docs/results.md, "The
    # 60-minute bar"). None = never split (per pose from the start is assist_per_pose)
    assist_split_below: float | None = training_only(None)
    # training: motor headroom as part of the help. Each assisted episode's motors get their
    # no-load speeds times 1 + assist_motor_speed * s_ep (s_ep: the episode's time factor, with
    # the spread), so the torque-speed droop (robots.spec velocity_limit) comes back as s falls;
    # unassisted (dropout) episodes and the evaluation protocol have the robot's own motors
    assist_motor_speed: float = training_only(0.0)
    # who observes the applied assist wrench: "teacher" = its six slots of x_t (the paper: the
    # teacher encoder distils "privileged force parameters"); "critic" = the six slots of x_t are
    # zero and the wrench is appended to the critic state s_t instead (asymmetric actor-critic:
    # the actor cannot tell how much help an episode has, the value estimate can)
    assist_observed: str = "teacher"
    # training: fraction of resets that start part-way up one of the policy's own earlier assisted
    # rises (a state drawn from a FIFO of `rise_start_capacity` recorded states, rise_starts.py),
    # unassisted and without the unactuated window: reference-state initialization from the
    # training's own rises; flat ground only (states are stored relative to the spawn point)
    rise_starts: float = training_only(0.0)
    rise_start_capacity: int = training_only(5000)
    # how a rise start's state is drawn: "uniform" over the bank or "frontier" (a reverse
    # curriculum: start heights the policy gets up from about half the time drawn most)
    rise_start_draw: str = training_only("uniform")
    # each committed rise also enters the bank as its mirror image (y -> -y, pose left <-> right)
    rise_start_mirror: bool = training_only(False)
    # when a finished training episode counts as a success, for every training-side episode
    # statistic (the episode_success band, the pose curriculum, the rise starts' outcomes, the
    # logged assisted/unassisted success): "end_height" = base above h_succ at the episode's end;
    # "rose_and_held" = the evaluation's rule (metrics.py): rose above h_succ and never dropped
    # below h_fall afterwards. They differ where a 20 s episode does not end standing still
    episode_success: str = training_only("end_height")
    # contact friction from the DR table's robot friction mu ~ U(0.1, 1.7): "average" = the
    # paper's simulator (IsaacGym/PhysX averages the two shapes' coefficients with the ground's
    # 1.0: (mu + 1) / 2 in [0.55, 1.35]); "robot" = mu itself ([0.1, 1.7]; ice at the low end)
    friction_combine: str = "average"
    # contact restitution from the DR table's robot restitution e ~ U(0.3, 1.0), by the same
    # reasoning: "average" = PhysX's default with legged_gym's ground 0.0: e / 2 in [0.15, 0.5];
    # "robot" = e itself (PyBullet then bounces up to perfectly elastically)
    restitution_combine: str = "average"
    # the DR ranges sampled at reset (the paper's table by default; the evaluation protocol
    # always uses the table, see `evaluate.eval_config`); checkpoints written before the field
    # existed load the table, which is what they trained with
    dr: DomainRandomization = field(default_factory=DomainRandomization, metadata={"training_only": True})

    def __post_init__(self):
        def bad(name, value, valid):
            raise ValueError(f"{name} {value!r} is not valid; valid choices: {valid}")
        # counts and seeds must be whole numbers: 2.5 envs failed deep in the reset (an IndexError)
        # and seed -1 in numpy ("expected non-negative integer", no name)
        for name, valid in (("num_envs", "1..65536"), ("seed", ">= 0"), ("history", "1..50"),
                            ("terrain_levels", ">= 1"), ("initial_stage", "0, 1, 2"),
                            ("rise_start_capacity", "1..10000000")):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Integral):
                bad(name, v, f"an integer {valid}")
            object.__setattr__(self, name, int(v))   # a numpy integer as a Python one (JSON, the backends)
        if self.seed < 0:
            bad("seed", self.seed, "an integer >= 0")
        if self.terrain_levels < 1:
            bad("terrain_levels", self.terrain_levels, "an integer >= 1")
        for name, ok, valid in (("action_clip", self.action_clip > 0, "> 0"), ("idle_s", self.idle_s > 0, "> 0"),
                                ("unactuated_s", self.unactuated_s >= 0, ">= 0"),
                                ("force_gate_mg", self.force_gate_mg >= 0, ">= 0"),
                                ("max_lin_cmd", self.max_lin_cmd >= 0, ">= 0"),
                                ("max_yaw_cmd", self.max_yaw_cmd >= 0, ">= 0")):
            if not ok:
                bad(name, getattr(self, name), valid)
        if self.robot not in ROBOTS:
            bad("robot", self.robot, ", ".join(ROBOTS))
        if self.backend not in BACKENDS:
            bad("backend", self.backend, ", ".join(BACKENDS))
        if self.backend not in TASK_BACKENDS[self.robot]:
            raise ValueError(f"backend {self.backend!r} is not valid for robot {self.robot!r}; valid choices: "
                             f"{', '.join(TASK_BACKENDS[self.robot])} (PyBullet has no joint armature, and G1's "
                             "light links are unstable there under HoST's gains; docs/results.md, \"G1\")")
        try:
            terrain_types(self.terrain)
        except ValueError:
            bad("terrain", self.terrain, ", ".join(TERRAIN_NAMES) + ", or types joined by '+'")
        if self.pose is not None:
            parts = self.pose.split("+")
            if not all(q in POSES for q in parts) or len(set(parts)) != len(parts):
                bad("pose", self.pose, ", ".join(POSES) + ", or distinct poses joined by '+'")
        if self.assist not in ASSIST_MODES:
            bad("assist", self.assist, ", ".join(ASSIST_MODES))
        if self.force_target not in ("final", "stage"):
            bad("force_target", self.force_target, "final, stage")
        if not 1 <= self.num_envs <= 65536:
            bad("num_envs", self.num_envs, "1..65536")
        if not 0.0 <= self.student_fraction <= 1.0:
            bad("student_fraction", self.student_fraction, "0..1")
        if not 1.0 <= self.episode_s <= 600:
            bad("episode_s", self.episode_s, "1..600")
        if self.single_stage not in (None, 0, 1, 2):
            bad("single_stage", self.single_stage, "None, 0, 1, 2")
        if not 0.0 <= self.assist_dropout <= 1.0:
            bad("assist_dropout", self.assist_dropout, "0..1")
        if not 0.0 <= self.assist_spread <= 1.0:
            bad("assist_spread", self.assist_spread, "0..1")
        # one s per pose (from the start or after the split) needs each pose's band on its own episodes
        per_pose_band = self.force.schedule == "adaptive" and self.force.adapt_statistic == "episode_success"
        if self.assist_per_pose and not per_pose_band:
            bad("assist_per_pose", self.assist_per_pose,
                "False, or True with force.schedule 'adaptive' and force.adapt_statistic 'episode_success'")
        if self.assist_split_below is not None and (
                self.assist_per_pose or not per_pose_band or not 0.0 <= self.assist_split_below <= 1.0):
            bad("assist_split_below", self.assist_split_below,
                "None, or 0..1 with force.schedule 'adaptive', force.adapt_statistic 'episode_success' "
                "and assist_per_pose False (per pose from the start)")
        if not 0.0 <= self.assist_motor_speed <= 100.0:
            bad("assist_motor_speed", self.assist_motor_speed, "0..100")
        if not 0.0 <= self.rise_starts <= 1.0:
            bad("rise_starts", self.rise_starts, "0..1")
        if self.rise_starts > 0 and self.terrain != "flat":
            bad("terrain", self.terrain, "flat (rise_starts > 0 stores states relative to a flat spawn point)")
        if self.rise_start_draw not in RISE_START_DRAWS:
            bad("rise_start_draw", self.rise_start_draw, ", ".join(RISE_START_DRAWS))
        if self.episode_success not in EPISODE_SUCCESS_RULES:
            bad("episode_success", self.episode_success, ", ".join(EPISODE_SUCCESS_RULES))
        if not 1 <= self.rise_start_capacity <= 10_000_000:
            bad("rise_start_capacity", self.rise_start_capacity, "1..10000000")
        if self.assist_observed not in ASSIST_OBSERVERS:
            bad("assist_observed", self.assist_observed, ", ".join(ASSIST_OBSERVERS))
        if self.friction_combine not in FRICTION_COMBINE:
            bad("friction_combine", self.friction_combine, ", ".join(FRICTION_COMBINE))
        if self.restitution_combine not in RESTITUTION_COMBINE:
            bad("restitution_combine", self.restitution_combine, ", ".join(RESTITUTION_COMBINE))
        if self.initial_stage not in (0, 1, 2):
            bad("initial_stage", self.initial_stage, "0, 1, 2")
        if self.stood_reward_stage not in (None, 0, 1, 2):
            bad("stood_reward_stage", self.stood_reward_stage, "None, 0, 1, 2")
        if self.stage_heights is not None and not (
                len(self.stage_heights) == 3 and 0 < self.stage_heights[0] < self.stage_heights[1]
                < self.stage_heights[2] <= 2.0):
            bad("stage_heights", self.stage_heights, "None (the robot's) or three increasing heights in (0, 2] m")
        # a checkpoint's JSON-like config brings the rows back as lists
        object.__setattr__(self, "reward_weights", tuple(tuple(r) for r in self.reward_weights))
        names = [r[0] if r else None for r in self.reward_weights]
        for r in self.reward_weights:
            if not (len(r) == 4 and r[0] in TERMS and all(
                    w is None or (isinstance(w, (int, float)) and not isinstance(w, bool) and abs(w) < float("inf"))
                    for w in r[1:])):
                bad("reward_weights", r, f"(term, w0, w1, w2) with a term of {', '.join(TERMS)} and "
                                         "each weight a finite number or None (off in that stage)")
            if names.count(r[0]) > 1:
                bad("reward_weights", r, "one row per term")
        object.__setattr__(self, "reward_poses", tuple((r[0], tuple(r[1])) if len(r) == 2 and not isinstance(r[1], str)
                                                       else tuple(r) for r in self.reward_poses))
        pose_terms = [r[0] if r else None for r in self.reward_poses]
        for r in self.reward_poses:
            if not (len(r) == 2 and r[0] in TERMS and len(r[1]) > 0 and set(r[1]) <= set(POSES)
                    and len(set(r[1])) == len(r[1])):
                bad("reward_poses", r, f"(term, poses) with a term of {', '.join(TERMS)} and poses distinct ones "
                                       f"of {', '.join(POSES)}")
            if pose_terms.count(r[0]) > 1:
                bad("reward_poses", r, "one row per term")
        if not isinstance(self.dr, DomainRandomization):
            bad("dr", self.dr, "a DomainRandomization")
        if not 1 <= self.history <= 50:
            bad("history", self.history, "1..50")
