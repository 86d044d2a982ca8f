"""The compared methods as named presets: the same reward code and budget for all.

Each method is a `Method(task overrides, learner overrides, learner class)`; variants only
configure or subclass what `ftsr_bench` defines.

| method               | what differs from `ftsr`                                          |
|----------------------|-------------------------------------------------------------------|
| `ftsr`               | force guidance (Eq. 4) + cost critics (beta 0.01), SWR, CTS       |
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
| `no_force`           | plain PPO, no assistance                                          |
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


METHODS = {m.name: m for m in (
    Method("ftsr"),
    Method("ftsr_beta0p001", {"ppo.cost_beta": (0.001, 0.001)}),
    Method("force_curriculum", {"task.assist": "curriculum", "ppo.use_costs": False}),
    Method("no_force_guidance", {"ppo.cost_beta": (0.0, 0.0)}),
    # the paper's Force0.02 is 20x its beta (0.02 against 0.001): the same contrast here, 20x
    # the default beta (PPOConfig.cost_beta, 0.01)
    Method("force_0p02", {"ppo.cost_beta": (0.2, 0.2)}),
    Method("no_swr", {"task.single_stage": 2}),
    # the paper's "w/o T-S": a standard actor-critic, proprioception only in actor and critics
    Method("no_teacher_student", {"task.student_fraction": 0.0, "ppo.teacher_student": False,
                                  "ppo.privileged_critic": False}),
    # the same actor with critics that still see the privileged state (asymmetric actor-critic)
    Method("no_teacher_student_asym", {"task.student_fraction": 0.0, "ppo.teacher_student": False}),
    # both of FTSR's learner parts off at once (the assist and the stage-wise rewards kept):
    # plain PPO with the decaying assist, which stood up faster than FTSR in a CPU prototype
    Method("ppo_force_guidance", {"task.student_fraction": 0.0, "ppo.teacher_student": False,
                                  "ppo.use_costs": False}, learner="TaskPPO"),
    Method("rma_teacher", {"task.student_fraction": 0.0}, eval_as_teacher=True),
    Method("host", {"task.assist": "curriculum", "task.relative_actions": True, "ppo.use_costs": False,
                    "ppo.reward_groups": ("task", "regularization", "style"), "ppo.group_weights": (2.5, 0.1, 1.0)},
           learner="TaskPPO"),
    Method("no_force", {"task.assist": "none", "ppo.use_costs": False}, learner="TaskPPO"),
    Method("walk_pretrain", {"task.assist": "none", "task.standing_reset": True, "task.single_stage": 2,
                             "task.unactuated_s": 0.0, "ppo.use_costs": False}),
)}


def get(name: str) -> Method:
    if name not in METHODS:
        raise ValueError(f"unknown method {name!r}; valid choices: {', '.join(METHODS)}")
    return METHODS[name]
