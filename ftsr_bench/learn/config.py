"""Learner configuration: one frozen, validated dataclass; presets per method live in baselines/."""
from __future__ import annotations

import numbers
from dataclasses import dataclass

from ..rewards import REWARD_GROUPS

NETWORK_PRESETS = {
    "cpu": ((256, 128, 64), (128, 64)),       # actor/critic hidden, encoder hidden
    "paper": ((512, 256, 128), (256, 128)),   # the paper's Table I
}
UPDATE_PRECISIONS = ("float32", "bfloat16")
BF16_CPU_FLAGS = ("avx512_bf16", "amx_bf16")   # x86 instructions that run a bf16 matmul natively
IMITATION_POSE_DRAWS = ("equal", "size")   # learn/imitation.py GroupedReplay
SYMMETRIES = ("none", "augment")


def cpu_bf16_matmul(cpuinfo: str | None = None) -> bool | None:
    """Whether this CPU multiplies bf16 natively (one of `BF16_CPU_FLAGS` in /proc/cpuinfo's
    flags); None where that cannot be read. Without them torch converts, and a bf16 update
    measured ~4x slower than float32 (docs/results.md, "Learner timing")."""
    if cpuinfo is None:
        try:
            with open("/proc/cpuinfo") as f:
                cpuinfo = f.read()
        except OSError:
            return None
    flags = set()
    for line in cpuinfo.splitlines():
        if line.startswith("flags"):
            flags.update(line.partition(":")[2].split())
    if not flags:
        return None
    return any(f in flags for f in BF16_CPU_FLAGS)


@dataclass(frozen=True)
class PPOConfig:
    # rollout
    num_steps: int = 24                 # steps per env per iteration
    gamma: float = 0.99
    lam: float = 0.95
    # update
    epochs: int = 5
    minibatches: int = 4
    clip: float = 0.2
    value_coef: float = 1.0
    entropy_coef: float = 0.01
    max_grad_norm: float = 1.0
    learning_rate: float = 1e-3
    adaptive_lr: bool = True            # rsl_rl's KL rule with the closed-form Gaussian KL
    desired_kl: float = 0.01
    # the target while the task's help is off (s = 0; from the start for methods without force
    # guidance); None: desired_kl throughout. Why: with the help off, a 0.02 target swung the
    # deterministic policy by 30-70 points between checkpoints and 0.005 held it (docs/results.md, "The
    # 60-minute bar")
    desired_kl_unassisted: float | None = None
    lr_min: float = 1e-5
    lr_max: float = 1e-2
    # iterations (from iteration 0) in which the update fits the critics only: no surrogate,
    # entropy or auxiliary loss, the actor and its std unchanged, the learning rate held (with
    # the actor still the KL rule would raise it to lr_max). For a warm start whose critics are
    # fresh or fitted to another task (from walk_pretrain the shared critic is fresh: the source
    # has one unshared critic, whose tensors do not match by name). Measured: it does not remove the first update's KL spike from the
    # walking checkpoint (2.45 without, 3.56 at the first actor update after five warm-up
    # iterations); that is Adam's first steps at 1e-3, which learning_rate 1e-4 keeps at ~0.02
    critic_warmup: int = 0
    # policy
    network: str = "cpu"
    shared_critic: bool = False         # one critic trunk with a value head per critic (CPU speed)
    init_std: float = 1.0
    min_std: float = 0.05
    # cap on the policy std (None: none but the network's e^2): log_std is projected onto
    # log(max_std) after every optimizer step, so the gradient that would lower it still acts
    max_std: float | None = None
    normalize_obs: bool = True
    # FTSR
    # one per constraint (C1 force, C2 torque). The paper uses 0.001 at 8000 iterations x 4000
    # envs; at this suite's CPU budget (~10x fewer samples) 0.001 left the cost ~10 % of the
    # advantage signal and policies settled lower under the assist, so the default is 0.01.
    cost_beta: tuple[float, ...] = (0.01, 0.01)
    use_costs: bool = True              # False: costs ignored (beta = 0), still logged
    teacher_student: bool = True
    # the critics also see the privileged critic state s_t (height map, base height and
    # velocity): an asymmetric actor-critic. False: proprioception o_t only, as the paper's "w/o
    # T-S" (a standard actor-critic)
    privileged_critic: bool = True
    latent_dim: int = 12
    student_epochs: int = 5             # encoder MSE epochs after each PPO update
    student_lr: float = 1e-3
    reward_groups: tuple[str, ...] = () # HoST: one critic per reward group
    group_weights: tuple[float, ...] = ()
    # self-imitation (learn/imitation.py): c_I of L_imit, added to every PPO minibatch; 0 = off.
    # Kept are the training episodes that succeeded (TaskConfig.episode_success's rule) with a help level
    # (the episode's s_ep at its end) of at most imitation_max_scale, minus the unactuated window,
    # up to imitation_tail steps after first reaching the success height
    imitation_coef: float = 0.0
    imitation_max_scale: float = 0.0
    imitation_capacity: int = 20000     # samples (FIFO)
    imitation_batch: int = 512          # replayed samples per minibatch
    imitation_min_samples: int = 256    # no loss before the replay holds this many
    imitation_tail: int = 50            # steps kept after the first above the success height (1 s)
    imitation_per_pose: bool = False    # one FIFO per fallen pose (capacity / 4 each)
    imitation_pose_draw: str = "equal"  # with per_pose: "equal" shares per pose, or "size" (uniform over samples)
    # left-right symmetry (ftsr_bench/symmetry.py, PPO.mirror_losses): "augment" adds the
    # mirror loss on the actor mean (weight symmetry_coef) and the mirrored samples to the
    # critics' and E_s's regressions (~1.6x the update's FLOPs); the env must provide mirror_maps()
    symmetry: str = "none"
    symmetry_coef: float = 1.0
    device: str = "cpu"
    torch_threads: int = 0              # 0: all cores
    # matmuls of the update's forward/backward passes in bfloat16 (torch.autocast; weights,
    # optimizer, losses and the log-probability ratio stay float32). The update is FLOP-bound
    # on a CPU; with AVX512-BF16 a bf16 matmul is ~2.7x faster here. Collection stays float32.
    update_precision: str = "float32"   # float32 | bfloat16
    # torch.compile the minibatch losses (needs a C++ compiler; ~12-20 s of compilation in the first update)
    compile_update: bool = False

    def __post_init__(self):
        def check(cond, name, value, valid):
            if not cond:
                raise ValueError(f"PPOConfig.{name} = {value!r} is not valid; valid: {valid}")
        for name in ("num_steps", "epochs", "minibatches", "critic_warmup", "latent_dim", "student_epochs",
                     "imitation_capacity", "imitation_batch", "imitation_min_samples", "imitation_tail",
                     "torch_threads"):
            v = getattr(self, name)   # a float count failed deep in the rollout buffer or a range()
            check(isinstance(v, numbers.Integral) and not isinstance(v, bool), name, v, "an integer")
            object.__setattr__(self, name, int(v))   # a numpy integer as a Python one (JSON)
        check(self.network in NETWORK_PRESETS, "network", self.network, ", ".join(NETWORK_PRESETS))
        check(1 <= self.num_steps <= 10000, "num_steps", self.num_steps, "1..10000")
        check(0 < self.gamma < 1, "gamma", self.gamma, "(0, 1)")
        check(0 <= self.lam <= 1, "lam", self.lam, "[0, 1]")
        check(self.epochs >= 1 and self.minibatches >= 1, "epochs/minibatches",
              (self.epochs, self.minibatches), ">= 1")
        check(self.learning_rate > 0, "learning_rate", self.learning_rate, "> 0")
        check(self.desired_kl > 0, "desired_kl", self.desired_kl, "> 0")
        check(self.desired_kl_unassisted is None or self.desired_kl_unassisted > 0, "desired_kl_unassisted",
              self.desired_kl_unassisted, "None or > 0")
        check(self.critic_warmup >= 0, "critic_warmup", self.critic_warmup, ">= 0 (0 = off)")
        check(self.entropy_coef >= 0, "entropy_coef", self.entropy_coef, ">= 0")
        check(self.student_epochs >= 0, "student_epochs", self.student_epochs, ">= 0")
        check(self.clip > 0 and self.value_coef >= 0 and self.max_grad_norm > 0, "clip/value_coef/max_grad_norm",
              (self.clip, self.value_coef, self.max_grad_norm), "clip > 0, value_coef >= 0, max_grad_norm > 0")
        check(self.latent_dim >= 1, "latent_dim", self.latent_dim, ">= 1")
        check(0 < self.lr_min <= self.lr_max and self.student_lr > 0, "lr_min/lr_max/student_lr",
              (self.lr_min, self.lr_max, self.student_lr), "0 < lr_min <= lr_max, student_lr > 0")
        check(self.init_std > 0 and self.min_std > 0, "init_std/min_std", (self.init_std, self.min_std), "> 0")
        check(self.max_std is None or self.max_std >= self.min_std, "max_std", self.max_std,
              f"None or >= min_std ({self.min_std})")
        check(self.imitation_coef >= 0, "imitation_coef", self.imitation_coef, ">= 0 (0 = off)")
        check(0 <= self.imitation_max_scale <= 1, "imitation_max_scale", self.imitation_max_scale, "[0, 1]")
        check(self.imitation_capacity >= 1 and self.imitation_batch >= 1 and self.imitation_min_samples >= 1
              and self.imitation_tail >= 0, "imitation_capacity/batch/min_samples/tail",
              (self.imitation_capacity, self.imitation_batch, self.imitation_min_samples, self.imitation_tail),
              ">= 1 (tail >= 0)")
        check(self.imitation_pose_draw in IMITATION_POSE_DRAWS, "imitation_pose_draw", self.imitation_pose_draw,
              ", ".join(IMITATION_POSE_DRAWS))
        check(self.imitation_pose_draw == "equal" or self.imitation_per_pose, "imitation_pose_draw",
              self.imitation_pose_draw, "'equal' unless imitation_per_pose (the draw is among per-pose FIFOs)")
        check(len(self.group_weights) == len(self.reward_groups), "group_weights", self.group_weights,
              "one weight per reward group")
        unknown = [g for g in self.reward_groups if g not in REWARD_GROUPS]
        check(not unknown, "reward_groups", self.reward_groups, ", ".join(REWARD_GROUPS))
        check(self.symmetry_coef >= 0, "symmetry_coef", self.symmetry_coef, ">= 0")
        check(self.symmetry in SYMMETRIES, "symmetry", self.symmetry, ", ".join(SYMMETRIES))
        check(self.update_precision in UPDATE_PRECISIONS, "update_precision", self.update_precision,
              ", ".join(UPDATE_PRECISIONS))
        check(self.device.split(":")[0] in ("cpu", "cuda"), "device", self.device, "cpu, cuda")
