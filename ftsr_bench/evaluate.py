"""Evaluation protocol: no assist force, no observation noise, fixed seeds, all four initial
poses in equal numbers, 10 s episodes, per terrain; the deployable (student) policy."""
from __future__ import annotations

import dataclasses

import numpy as np
import torch

from . import checkpoint
from .config import DomainRandomization, TaskConfig, training_only_fields
from .learn.config import NETWORK_PRESETS
from .learn.networks import ActorCritic
from .metrics import NEAR_MISS_M, EpisodeMetrics, summarize
from .task import FINAL_STATE_FIELDS, FallRecoveryTask
from backends.terrain import spawn_type_of

EVAL_EPISODE_S = 10.0
EVAL_FRICTION_COMBINE = "average"   # the paper's simulator's contact friction (TaskConfig.friction_combine)
EVAL_RESTITUTION_COMBINE = "average"   # and its contact restitution (TaskConfig.restitution_combine)


def level_keys(terrain, tiles) -> np.ndarray:
    """The per-level key of each env's tile: its level ("1" = easiest) when the tiles are all of
    one type, "type/level" when they mix types (level 3 of slopes says nothing about level 3 of
    steps)."""
    tiles = np.asarray(tiles, dtype=np.int64)
    types = np.array(terrain.tile_types())[tiles]
    level = terrain.tile_levels(tiles).astype(str)
    if len(set(types.tolist())) == 1:
        return level
    return np.char.add(np.char.add(types, "/"), level)


def policy_from_checkpoint(path):
    """-> (ActorCritic in eval mode, TaskConfig, PPOConfig, checkpoint dict)."""
    d, task_cfg, ppo_cfg = checkpoint.load(path)
    import robots
    from .task import observation_dims
    spec = robots.get(task_cfg.robot)
    J = spec.num_joints
    dims = observation_dims(spec, task_cfg)
    n_heads = max(1, len(ppo_cfg.reward_groups))
    policy_state = d["state"]["policy"]
    hidden, enc = NETWORK_PRESETS[ppo_cfg.network]
    if ppo_cfg.shared_critic and any(k.startswith("critic.") for k in policy_state):
        last = max(int(k.split(".")[1]) for k in policy_state if k.startswith("critic."))
        n_values = policy_state[f"critic.{last}.weight"].shape[0]
    else:
        n_values = sum(1 for k in policy_state if k.startswith("critics.") and k.endswith(".0.weight"))
    ac = ActorCritic(dims, J, hidden, enc, max(n_values, n_heads), ppo_cfg.teacher_student,
                     ppo_cfg.latent_dim, ppo_cfg.init_std, ppo_cfg.min_std, ppo_cfg.normalize_obs,
                     ppo_cfg.shared_critic, ppo_cfg.privileged_critic)
    try:
        ac.load_state_dict(policy_state)
    except RuntimeError as e:
        raise checkpoint.CheckpointError(f"checkpoint {str(path)!r} does not match its configuration: "
                                         f"{str(e).splitlines()[0]}") from None
    ac.eval()
    # inference batches are small: one intra-op thread avoids oversubscription with MuJoCo's
    torch.set_num_threads(1)
    return ac, task_cfg, ppo_cfg, d


def policy_actions(ac, obs, as_teacher=False):
    """Deterministic actions (numpy) of the task's observation groups; the student path
    (proprioception + history) unless as_teacher."""
    n = len(obs["policy"])
    with torch.no_grad():
        g = {k: torch.as_tensor(v, dtype=torch.float32) for k, v in obs.items()}
        g["is_student"] = torch.full((n,), not as_teacher, dtype=torch.bool)
        return ac.act_mean(g).numpy()


def run_policy(ac, task, steps, as_teacher=False, metrics=None, on_step=None):
    obs = task.obs
    for _ in range(steps):
        obs, _, _, _, info = task.step(policy_actions(ac, obs, as_teacher))
        if metrics is not None:
            # the metrics need the pre-reset state of envs that just finished: the reset moved
            # them to a new spawn (read after it, that step was a jump of each wheel to the spawn:
            # E_feet ~45 cm^2 for a robot standing still)
            s = task.state
            metrics.update(_pre_reset(info, task.height, "height"),
                           *(_pre_reset(info, getattr(s, f), f) for f in FINAL_STATE_FIELDS))
        if on_step is not None:
            on_step(task, info)
    return obs


def _pre_reset(info, current, field):
    """`current` (the task's state after this step's resets) with the rows of the envs that
    finished at this step replaced by the state they finished in."""
    if "final_ids" not in info:
        return current
    out = current.copy()
    out[info["final_ids"]] = info["final_height"] if field == "height" else info["final_state"][field]
    return out


def eval_config(task_cfg: TaskConfig, backend, terrain, num_envs, seed, pose=None, command=None,
                as_teacher=False, randomize=True, standing=False, spawn_type=None,
                friction_combine=EVAL_FRICTION_COMBINE,
                restitution_combine=EVAL_RESTITUTION_COMBINE, dr=None) -> TaskConfig:
    """The evaluation protocol's task: fixed whatever the policy was trained with (every
    TaskConfig field marked training-only is at its default: staggered starts, assist dropout and
    spread, pose curriculum, per-pose help, rise-state starts are off, and the stage heights are
    the robot's; the episode length and unactuated window are the protocol's; the
    DR friction and restitution rules are the protocol's, EVAL_FRICTION_COMBINE and
    EVAL_RESTITUTION_COMBINE, by default; the DR ranges are the paper's table unless `dr` is
    given, a diagnostic such as scripts/dr_sensitivity.py)."""
    protocol = training_only_fields()   # every field the schema marks training-only, at its default
    protocol.update(
        backend=backend, terrain=terrain, num_envs=num_envs, seed=seed,
        assist="none", episode_s=EVAL_EPISODE_S, pose=pose, balanced_poses=pose is None,
        standing_reset=standing, unactuated_s=0.0 if standing else TaskConfig.unactuated_s,
        fixed_command=None if command is None else (float(command), 0.0, 0.0),
        student_fraction=0.0 if as_teacher else 1.0, randomize=randomize, spawn_type=spawn_type,
        friction_combine=friction_combine, restitution_combine=restitution_combine,
        dr=DomainRandomization() if dr is None else dr, single_stage=2 if command is not None else task_cfg.single_stage)
    return dataclasses.replace(task_cfg, **protocol)


def with_fixed_assist(cfg: TaskConfig, scale: float) -> TaskConfig:
    """The same task with Eq. 4's force guidance at a fixed s (diagnostics: what a policy does
    while assisted); combine with `eval_config` so no training-only option (e.g. dropout) leaks in."""
    return dataclasses.replace(cfg, assist="guidance", force=dataclasses.replace(
        cfg.force, schedule="adaptive", adapt_start=float(scale)))


def evaluate(ac, task_cfg: TaskConfig, backend, terrain, episodes, seed, pose=None, command=None,
             num_envs=200, as_teacher=False, randomize=True, standing=False, assist_scale=None,
             friction_combine=EVAL_FRICTION_COMBINE, restitution_combine=EVAL_RESTITUTION_COMBINE,
             dr=None):
    """Runs `episodes` episodes of 10 s; returns the summary dict (public JSON keys).
    standing=True evaluates balance from standing resets instead of recovery (warm starts);
    assist_scale and dr (diagnostics only) replay with force guidance at that fixed s, and with
    those DR ranges instead of the paper's table."""
    per_env_all, env_tiles, sim_failures = [], [], 0
    remaining, round_ = episodes, 0
    spawn_type = spawn_type_of(terrain)
    while remaining > 0:
        n = min(num_envs, remaining)
        cfg = eval_config(task_cfg, backend, terrain, n, seed + 1000 * round_, pose, command, as_teacher,
                          randomize, standing, spawn_type, friction_combine, restitution_combine, dr)
        if assist_scale is not None:
            cfg = with_fixed_assist(cfg, assist_scale)
        task = FallRecoveryTask(cfg)
        m = EpisodeMetrics(n, task.leg_idx, task.spec.success_height, task.spec.fall_height,
                           unactuated_steps=task.unactuated_steps)
        blown = np.zeros(n, bool)

        def note_failures(task, info, blown=blown):
            blown[info["sim_failed"]] = True
        try:
            run_policy(ac, task, task.max_steps, as_teacher=as_teacher, metrics=m, on_step=note_failures)
        finally:
            task.backend.close()
        result = m.result()
        # an episode whose simulation blew up is not a rise (the task reset that env mid-episode)
        result["success"] = result["success"] & ~blown
        result["sim_failed"] = blown
        sim_failures += task.sim_failures
        per_env_all.append(result)
        env_tiles.append(task.tile)   # each env's tile: its type and difficulty level
        remaining -= n
        round_ += 1
    per_env = {k: np.concatenate([r[k] for r in per_env_all]) for k in per_env_all[0]}
    blown = per_env.pop("sim_failed")
    out = summarize(per_env)
    # simulator blow-ups: each was reset and its episode counted as a failure
    out["sim_failures"] = int(sim_failures)
    out["episodes_with_sim_failure"] = int(blown.sum())
    from .config import POSES
    if pose is None:
        idx = np.concatenate([np.arange(len(r["success"])) for r in per_env_all])
        out["per_pose_success"] = {p: float(100 * per_env["success"][idx % 4 == i].mean())
                                   for i, p in enumerate(POSES) if np.any(idx % 4 == i)}
    if terrain != "flat":
        tiles = np.concatenate(env_tiles)
        keys = level_keys(task.terrain, tiles)
        in_tile_order = dict.fromkeys(keys[np.argsort(tiles, kind="stable")].tolist())
        out["per_level_success"] = {k: float(100 * per_env["success"][keys == k].mean()) for k in in_tile_order}
    out.update({"backend": backend, "terrain": terrain, "seed": seed, "command": command,
                "randomized": randomize, "friction_combine": friction_combine,
                "restitution_combine": restitution_combine,
                "start": "standing" if standing else "fallen"})
    return out


def format_result(res: dict) -> str:
    """`ftsr-bench eval`'s result as a short table for people (the JSON has every key)."""
    def num(v, unit="", digits=2):
        return "-" if v is None else f"{v:.{digits}f}{unit}"
    lines = [f"{res.get('checkpoint', '')}  ({res.get('method', '')}, iteration {res.get('iteration', '')})",
             f"{res['backend']} {res['terrain']}, {res['episodes']} episodes, seed {res['seed']}, "
             f"{res['start']} start, no assist",
             "", f"success            {res['success_rate']:5.1f} %"]
    for p, v in res.get("per_pose_success", {}).items():
        lines.append(f"  from {p:<12} {v:5.1f} %")
    for level, v in res.get("per_level_success", {}).items():
        lines.append(f"  on level {level:<8} {v:5.1f} %")
    lines += [f"rose / fell after  {num(res.get('rose_rate'), ' %', 1)} / {num(res.get('fell_after_rising_rate'), ' %', 1)}",
              f"near miss          {num(res.get('near_miss_rate'), ' %', 1)}   (never above the success height, "
              f"peaked within {100 * NEAR_MISS_M:.0f} cm under it)",
              f"E_feet             {num(res['e_feet'], ' cm^2')}   (over the successful episodes)",
              f"E_smth             {num(res['e_smth'])}",
              f"E_engy             {num(res['e_engy'], ' J')}"]
    if res.get("sim_failures"):
        lines.append(f"simulator blow-ups {res['sim_failures']} (in {res['episodes_with_sim_failure']} episodes, "
                     "counted as failures)")
    return "\n".join(lines)


def evaluate_checkpoint(path, backend="mujoco", terrain="flat", episodes=200, seed=12345, pose=None,
                        command=None, num_envs=200, randomize=True, standing=False, friction_combine=EVAL_FRICTION_COMBINE,
                        restitution_combine=EVAL_RESTITUTION_COMBINE):
    import baselines
    ac, task_cfg, _, d = policy_from_checkpoint(path)
    as_teacher = baselines.METHODS[d["method"]].eval_as_teacher if d["method"] in baselines.METHODS else False
    res = evaluate(ac, task_cfg, backend, terrain, episodes, seed, pose, command, num_envs,
                   as_teacher=as_teacher, randomize=randomize, standing=standing,
                   friction_combine=friction_combine, restitution_combine=restitution_combine)
    res.update({"checkpoint": str(path), "method": d["method"],
                "iteration": int(d["state"].get("iteration", 0))})
    return res
