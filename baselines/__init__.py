"""The compared methods as named presets: the same reward code and budget for all.

Each method is a `Method(task overrides, learner overrides, learner class)`; variants only
configure or subclass what `ftsr_bench` defines.

`ftsr` is the default recipe (`FTSR_RECIPE`): the paper's method with the adaptive help
schedule and curricula that made it rise on this CPU budget, from the walking warm start, on
flat ground to iteration 2,500 and then on slopes and steps (docs/method.md). Its ablations are
that recipe with one change, as the paper's are of its method; `ftsr_paper` is the paper's own
configuration (the time schedule, t_tag at 3/8 of the iterations), kept to stay comparable.

| method               | what differs from `ftsr`                                          |
|----------------------|-------------------------------------------------------------------|
| `ftsr`               | force guidance (Eq. 4) + cost critics (beta 0.01), SWR, CTS       |
| `ftsr_paper`         | the paper's configuration: time schedule, 20 s episodes, mixed    |
|                      | terrain, no warm start or curricula (learns nothing at this size) |
| `ftsr_beta0p001`     | the paper's beta = 0.001                                          |
| `force_curriculum`   | HoST's force curriculum replaces force guidance (no cost terms)   |
| `no_force_guidance`  | Eq. 4 force applied, beta = 0 (no constraint)                     |
| `force_0p02`         | beta 20x the default (0.2): the paper's Force0.02 contrast        |
| `no_swr`             | r^w only (no stage-wise rewards), h_cmd = h3                      |
| `no_teacher_student` | proprioception-only actor and critics (a standard actor-critic)   |
| `no_teacher_student_asym` | proprioception-only actor, critics with the privileged state |
| `ppo_force_guidance` | Eq. 4 force applied, no cost critics, proprioception-only actor:  |
|                      | plain PPO with the decaying assist                                |
| `rma_teacher`        | all envs teachers (privileged upper bound)                        |
| `host`               | HoST: reward-group critics, action rescaler + force curriculum    |
|                      | (HoST's own configuration, not the recipe's)                      |
| `no_force`           | plain PPO, no assistance (the paper's configuration otherwise)    |
| `walk_pretrain`      | r^w only from standing resets (the paper's warm start)            |
"""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Method:
    """A method as data: settings of the recipe schema by dotted key (ftsr_bench.recipe), laid
    over the defaults, and the learner by its name in `ftsr_bench.learn.LEARNERS`."""
    name: str
    settings: dict = field(default_factory=dict)
    learner: str = "FTSR"
    eval_as_teacher: bool = False   # evaluate through the privileged encoder (rma_teacher)


WALK_START = "checkpoints/walk_pretrain_wheeled_biped.pt"   # shipped; relative to the project root

# the default recipe: what the paper's method needs beyond its Table V to rise within ~2,000
# iterations of 512 envs (each measured, docs/notebook/sixty_minute_attempts.md), then one
# terrain stage
FTSR_RECIPE = {
    "run.iterations": 4000, "run.init_from": WALK_START, "run.reset_std": 0.3, "run.eval_every": 100,
    "task.terrain": "flat", "task.episode_s": 6.0,
    # the help comes off as the policy succeeds (the adaptive band on episode success), not by time
    "task.force.schedule": "adaptive", "task.force.adapt_statistic": "episode_success",
    "task.force.adapt_giveback": 0.1,
    "task.initial_stage": 1, "task.stage_heights": (0.4, 0.7, 0.75),
    "task.pose_curriculum": True, "task.assist_dropout": 0.3, "task.assist_spread": 0.3,
    "task.assist_split_below": 0.2, "task.rise_starts": 0.3,
    "ppo.entropy_coef": 0.002, "ppo.desired_kl": 0.02, "ppo.desired_kl_unassisted": 0.005,
    "ppo.compile_update": True,
    # the help level in the critics' input only: a teacher that sees it learns to rise on it
    # and fails once it is gone (docs/notebook/default_recipe.md, "The teacher acts on the help it observes")
    "task.assist_observed": "critic",
    # stage 1's orientation credit only as far as the base is up: Table II's plain term pays an
    # upright trunk sitting on the ground, where three of four front-losing policies ended ("The sit")
    "task.reward_weights": (("orientation", -2.6, None, -10.0), ("orientation_at_height", None, -2.8, None)),
    # once the help is off on flat ground: the paper's slopes and steps, from the weights reached
    # (a fresh optimizer at a small learning rate; the rise bank holds flat-ground states only).
    # The flat stage is the issue's 2,500-iteration budget: the last poses' help came off at
    # 1,041-2,254 over seeds 21-23 ("Seed 23's back and left, and a flat stage to 2,500")
    "run.stages": ({"from_iteration": 2500, "settings": {
        "task.terrain": "slope+steps", "task.rise_starts": 0.0, "task.force.adapt_start": 0.0,
        "task.assist_split_below": None, "ppo.learning_rate": 1e-5, "ppo.desired_kl_unassisted": None,
        "run.eval_terrain": "slope+steps"}},),
}


def _ftsr(name, change=None, **kw):
    """An FTSR method: the default recipe with `change` (dotted settings) laid over it."""
    return Method(name, {**FTSR_RECIPE, **(change or {})}, **kw)


METHODS = {m.name: m for m in (
    _ftsr("ftsr"),
    Method("ftsr_paper"),
    _ftsr("ftsr_beta0p001", {"ppo.cost_beta": (0.001, 0.001)}),
    _ftsr("force_curriculum", {"task.assist": "curriculum", "ppo.use_costs": False}),
    _ftsr("no_force_guidance", {"ppo.cost_beta": (0.0, 0.0)}),
    # the paper's Force0.02 is 20x its beta (0.02 against 0.001): the same contrast here, 20x
    # the default beta (PPOConfig.cost_beta, 0.01)
    _ftsr("force_0p02", {"ppo.cost_beta": (0.2, 0.2)}),
    _ftsr("no_swr", {"task.single_stage": 2}),
    # the paper's "w/o T-S": a standard actor-critic, proprioception only in actor and critics
    _ftsr("no_teacher_student", {"task.student_fraction": 0.0, "ppo.teacher_student": False,
                                 "ppo.privileged_critic": False}),
    # the same actor with critics that still see the privileged state (asymmetric actor-critic)
    _ftsr("no_teacher_student_asym", {"task.student_fraction": 0.0, "ppo.teacher_student": False}),
    # both of FTSR's learner parts off at once (the assist and the stage-wise rewards kept):
    # plain PPO with the decaying assist, which stood up faster than FTSR in a CPU prototype
    _ftsr("ppo_force_guidance", {"task.student_fraction": 0.0, "ppo.teacher_student": False,
                                 "ppo.use_costs": False}, learner="TaskPPO"),
    _ftsr("rma_teacher", {"task.student_fraction": 0.0}, eval_as_teacher=True),
    Method("host", {"task.assist": "curriculum", "task.relative_actions": True, "ppo.use_costs": False,
                    "ppo.reward_groups": ("task", "regularization", "style", "post_task"),
                    "ppo.group_weights": (2.5, 0.1, 1.0, 1.0)},
           learner="TaskPPO"),
    Method("no_force", {"task.assist": "none", "ppo.use_costs": False}, learner="TaskPPO"),
    Method("walk_pretrain", {"task.assist": "none", "task.standing_reset": True, "task.single_stage": 2,
                             "task.unactuated_s": 0.0, "ppo.use_costs": False}),
)}


def get(name: str) -> Method:
    if name not in METHODS:
        raise ValueError(f"unknown method {name!r}; valid choices: {', '.join(METHODS)}")
    return METHODS[name]
