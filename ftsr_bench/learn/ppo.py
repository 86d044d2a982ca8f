"""PPO on any Gymnasium `VectorEnv` with Box spaces (rsl_rl's details), with the hooks FTSR
and its variants override.

One iteration (math in one place):
  rollout of T steps per env -> values V_k for every critic k (reward critics, cost critics)
  time-out bootstrapping:      r_t += gamma V_k(s_final) where the episode was truncated
  GAE per critic:              d_t = r_t + gamma V(s_{t+1}) (1 - done_t) - V(s_t)
                               A_t = d_t + gamma lam (1 - done_t) A_{t+1};  R_t = A_t + V(s_t)
  advantage (hook):            A = sum_g w_g std(A_g)   (std: standardized over the buffer)
  clipped surrogate:           L_pi = -E[min(rho A, clip(rho, 1 - eps, 1 + eps) A)]
  clipped value loss:          L_V = E[max((V - R)^2, (V_old + clip(V - V_old, -eps, eps) - R)^2)]
  loss:                        L_pi + c_V sum_k L_V,k - c_H H[pi]  (+ a hook's auxiliary loss)
  adaptive learning rate:      closed-form Gaussian KL; KL > 2 kl* -> lr / 1.5, KL < kl*/2 -> lr * 1.5

(~530 lines: the whole algorithm, collection to update with its state and warm start, kept in
one module so that the maths above reads against one file.)
"""
from __future__ import annotations

import contextlib
import math
import time
from dataclasses import asdict

import numpy as np
import torch
from gymnasium.spaces import Box
from gymnasium.vector import AutoresetMode

from .config import NETWORK_PRESETS, PPOConfig
from .networks import ActorCritic, Normalizer, drop_critic_inputs, drop_latent_inputs, mlp, widen_critic_inputs


HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)


def gaussian_logp(x, mean, std):
    """Log-density of a diagonal Gaussian, summed over the last axis."""
    return (-0.5 * ((x - mean) / std) ** 2 - torch.log(std) - HALF_LOG_2PI).sum(-1)


def gae(rewards, values, next_values, dones, gamma, lam):
    """rewards, values, next_values, dones: (T, N). Returns advantages, returns (T, N).
    next_values[t] is V(s_{t+1}) of the same env (ignored where done)."""
    T = rewards.shape[0]
    adv = torch.zeros_like(rewards)
    last = torch.zeros_like(rewards[0])
    for t in reversed(range(T)):
        nonterm = 1.0 - dones[t]
        delta = rewards[t] + gamma * next_values[t] * nonterm - values[t]
        last = delta + gamma * lam * nonterm * last
        adv[t] = last
    return adv, adv + values


def standardize(x, eps=1e-8):
    return (x - x.mean()) / (x.std() + eps)


class PPO:
    """`PPO(vec_env, PPOConfig())`, `.learn(total_env_steps)`, `.act(obs)`."""

    def __init__(self, vec_env, cfg: PPOConfig = PPOConfig(), seed: int = 0):
        self.env, self.cfg = vec_env, cfg
        if cfg.torch_threads:
            torch.set_num_threads(cfg.torch_threads)
        self.device = torch.device(cfg.device)
        torch.manual_seed(seed)
        self.num_envs = vec_env.num_envs
        act_space = vec_env.single_action_space
        spaces = {"observation": vec_env.single_observation_space, "action": act_space}
        for what, space in spaces.items():
            if not isinstance(space, Box):
                raise ValueError(f"PPO needs Box spaces; the env's {what} space is {space}")
        # NEXT_STEP (Gymnasium's default) returns the reset observation one step after the
        # episode's end, with reward 0: collect() would learn that step as a transition
        mode = getattr(vec_env, "metadata", {}).get("autoreset_mode")
        if mode != AutoresetMode.SAME_STEP:
            raise ValueError(f"PPO needs a VectorEnv with SAME_STEP autoreset, got {mode}; valid: "
                             "vector_kwargs={'autoreset_mode': AutoresetMode.SAME_STEP} in gymnasium.make_vec")
        self.action_dim = int(np.prod(act_space.shape))
        self.act_low = torch.as_tensor(act_space.low, dtype=torch.float32)
        self.act_high = torch.as_tensor(act_space.high, dtype=torch.float32)
        obs, info = vec_env.reset(seed=seed)
        self.obs = self._groups(obs, info)
        self.dims = {k: v.shape[1] for k, v in self.obs.items() if k != "is_student"}
        self.num_reward_heads = max(1, len(cfg.reward_groups))
        self.num_costs = self._num_costs(info)
        hidden, enc_hidden = NETWORK_PRESETS[cfg.network]
        self.policy = ActorCritic(self.dims, self.action_dim, hidden, enc_hidden,
                                  self.num_reward_heads + self.num_costs, cfg.teacher_student,
                                  cfg.latent_dim, cfg.init_std, cfg.min_std, cfg.normalize_obs,
                                  cfg.shared_critic, cfg.privileged_critic).to(self.device)
        # E_s has its own optimizer (Algorithm 1: MSE epochs after the PPO update); lists, not
        # sets, so the parameter order (and so a resumed optimizer state) is deterministic
        student = list(self.policy.student_encoder.parameters()) if self.policy.ts else []
        sid = {id(p) for p in student}
        self.rl_params = [p for p in self.policy.parameters() if id(p) not in sid]
        self.optimizer = torch.optim.Adam(self.rl_params, lr=cfg.learning_rate)
        self.student_optimizer = torch.optim.Adam(student, lr=cfg.student_lr) if student else None
        # torch.compile fuses the minibatch's forward/backward (elementwise ops around the
        # matmuls); the first minibatch pays the compilation
        self._losses = torch.compile(self.minibatch_losses) if cfg.compile_update else self.minibatch_losses
        self._mirror = torch.compile(self.mirror_losses) if cfg.compile_update else self.mirror_losses
        self.lr = cfg.learning_rate
        self.mirror = self._mirror_maps(vec_env) if cfg.symmetry == "augment" else None
        self.iteration = 0
        self.total_steps = 0
        self._ep_return = np.zeros(self.num_envs)
        self._ep_length = np.zeros(self.num_envs, dtype=np.int64)
        self.episode_returns: list[float] = []   # completed episodes (undiscounted, env reward)
        self.episode_lengths: list[int] = []

    # -- env adapter (the one numpy -> torch conversion point) -----------------------------
    def _t(self, x):
        return torch.as_tensor(np.asarray(x), dtype=torch.float32, device=self.device)

    def _groups(self, obs, info):
        if isinstance(info, dict) and "groups" in info:
            g = {k: self._t(v) for k, v in info["groups"].items()}
            g["is_student"] = torch.as_tensor(info["is_student"], device=self.device)
        else:
            o = self._t(obs)
            g = {"policy": o.reshape(o.shape[0], -1),   # any batch size (act), one row per observation
                 "is_student": torch.zeros(o.shape[0], dtype=torch.bool, device=self.device)}
        dims = getattr(self, "dims", None)   # set in __init__ from the env's first observations
        if dims is not None and g["policy"].shape[1] != dims["policy"]:
            raise ValueError(f"observations of shape {tuple(g['policy'].shape)}; valid: (batch, {dims['policy']})")
        return g

    def _mirror_maps(self, vec_env):
        """The env's left-right mirror per observation group and for the action, as (index,
        sign) tensors (symmetry.py); an env without them has no symmetry terms."""
        maps = getattr(vec_env, "mirror_maps", None)
        if maps is None:
            raise ValueError(f"symmetry 'augment' needs an env with mirror_maps(); "
                             f"{type(vec_env).__name__} has none (valid: symmetry 'none')")
        return {k: (torch.as_tensor(m.perm, dtype=torch.long, device=self.device),
                    torch.as_tensor(m.sign, dtype=torch.float32, device=self.device))
                for k, m in maps().items()}

    def mirrored(self, key, x):
        """x mirrored by the env's map for `key` (an observation group or "action")."""
        perm, sign = self.mirror[key]
        return x[..., perm] * sign

    def mirrored_groups(self, obs: dict) -> dict:
        """Every observation group mirrored (flags such as is_student as they are)."""
        return {k: self.mirrored(k, v) if k in self.mirror else v for k, v in obs.items()}

    def _num_costs(self, info):
        return 0

    def _costs(self, info):
        return None

    def _rewards(self, reward, info):
        """(N, num_reward_heads) rewards."""
        return self._t(reward).view(-1, 1)

    def _final_groups(self, info, ids):
        if "final_obs_groups" in info:
            g = {k: self._t(v) for k, v in info["final_obs_groups"].items()}
        else:
            fo = info["final_obs"]
            fo = np.stack([fo[i] for i in ids]) if fo.dtype == object else fo[ids]
            g = {"policy": self._t(fo).view(len(ids), -1)}
        g["is_student"] = self.obs["is_student"][torch.as_tensor(ids)]
        return g

    # -- acting -----------------------------------------------------------------------------
    @torch.no_grad()
    def act(self, obs, deterministic: bool = True, info=None):
        """Actions (numpy) for a batch of observations (Box obs, or the task's groups in info)."""
        g = self._groups(obs, info if info is not None else {})
        mean, std, _ = self.policy(g)
        a = mean if deterministic else mean + std * torch.randn_like(mean)
        return a.cpu().numpy()

    def _env_action(self, a):
        return torch.clamp(a, self.act_low, self.act_high).cpu().numpy()

    # -- rollout ------------------------------------------------------------------------------
    @torch.no_grad()
    def collect(self):
        cfg, T, N = self.cfg, self.cfg.num_steps, self.num_envs
        buf = {"obs": [], "actions": [], "logp": [], "mean": [], "std": [], "values": [],
               "rewards": [], "costs": [], "dones": [], "next_values": []}
        for t in range(T):
            obs = self.obs
            if self.mirror is None:
                self.policy.update_normalizers(obs)
            else:   # symmetric statistics: normalizing commutes with the mirror
                obs_m = self.mirrored_groups(obs)
                self.policy.update_normalizers({k: torch.cat([v, obs_m[k]]) for k, v in obs.items()})
            mean, std, values = self.policy(obs)
            a = mean + std * torch.randn_like(mean)
            logp = gaussian_logp(a, mean, std)
            nobs, reward, term, trunc, info = self.env.step(self._env_action(a))
            self._on_step(obs, a, info)
            r = self._rewards(reward, info)
            c = self._costs(info)
            nxt = self._groups(nobs, info)
            done = np.logical_or(term, trunc)
            ids = np.flatnonzero(done)
            self._ep_return += np.asarray(reward, dtype=np.float64)
            self._ep_length += 1
            for i in ids:
                self.episode_returns.append(float(self._ep_return[i]))
                self.episode_lengths.append(int(self._ep_length[i]))
            self._ep_return[ids] = 0.0
            self._ep_length[ids] = 0
            if len(ids):
                # values of the true final states: bootstrap truncated episodes (time-outs)
                final_v = self.policy.values(self._final_groups(info, ids))
                trunc_t = self._t(np.asarray(trunc)[ids]).unsqueeze(-1)
                k = self.num_reward_heads
                r[ids] += cfg.gamma * final_v[:, :k] * trunc_t
                if c is not None:
                    c[ids] += cfg.gamma * final_v[:, k:] * trunc_t
                self._on_episode_end(info, ids)
            for key, v in (("obs", obs), ("actions", a), ("logp", logp), ("mean", mean), ("std", std),
                           ("values", values), ("rewards", r), ("costs", c),
                           ("dones", self._t(done))):
                buf[key].append(v)
            self.obs = nxt
        # V(s_{t+1}) is the next row's value (where not done: a done row's next value is unused);
        # only the state after the last step needs its own critic pass.
        buf["next_values"] = buf["values"][1:] + [self.policy.values(self.obs)]
        self.total_steps += T * N
        out = {k: (torch.stack(v) if k != "obs" and v[0] is not None else v) for k, v in buf.items()}
        out["obs"] = {k: torch.stack([o[k] for o in buf["obs"]]) for k in buf["obs"][0]}
        return out

    def _on_step(self, obs, actions, info):
        """Each step, before the episode-end handling: the observations acted on, the actions, the step's info."""

    def _on_episode_end(self, info, ids):
        pass

    # -- advantages (hook) --------------------------------------------------------------------
    def compute_advantages(self, b):
        cfg, k = self.cfg, self.num_reward_heads
        v, nv, d = b["values"], b["next_values"], b["dones"]
        adv_r, ret_r = zip(*[gae(b["rewards"][..., i], v[..., i], nv[..., i], d, cfg.gamma, cfg.lam)
                             for i in range(k)])
        b["adv_r"], b["ret_r"] = torch.stack(adv_r, -1), torch.stack(ret_r, -1)
        if self.num_costs:
            adv_c, ret_c = zip(*[gae(b["costs"][..., i], v[..., k + i], nv[..., k + i], d, cfg.gamma, cfg.lam)
                                 for i in range(self.num_costs)])
            b["adv_c"], b["ret_c"] = torch.stack(adv_c, -1), torch.stack(ret_c, -1)
            b["returns"] = torch.cat([b["ret_r"], b["ret_c"]], -1)
        else:
            b["returns"] = b["ret_r"]
        b["advantages"] = self.combine_advantages(b)

    def combine_advantages(self, b):
        """A = sum_g w_g std(A_g); one reward critic: A = std(A_r)."""
        w = self.cfg.group_weights or (1.0,)
        return sum(wi * standardize(b["adv_r"][..., i]) for i, wi in enumerate(w))

    # -- update ---------------------------------------------------------------------------------
    def update(self, b):
        cfg = self.cfg
        T, N = b["dones"].shape
        M = T * N
        flat = lambda x: x.reshape(M, *x.shape[2:])  # noqa: E731
        obs = {k: flat(v) for k, v in b["obs"].items()}
        actions, old_logp = flat(b["actions"]), flat(b["logp"])
        old_mean, old_std = flat(b["mean"]), flat(b["std"])
        old_values, returns, adv = flat(b["values"]), flat(b["returns"]), flat(b["advantages"])
        mb = M // cfg.minibatches
        prepared = self.policy.prepare(obs)
        if cfg.update_precision != "float32":
            old_mean, old_logp = self._reference_stats(prepared, actions, old_mean, old_logp)
        # symmetry: every sample's mirror image, row for row (symmetry.py)
        prepared_m = None if self.mirror is None else self.policy.prepare(self.mirrored_groups(obs))
        stats = {"loss/surrogate": 0.0, "loss/value": 0.0, "loss/entropy": 0.0, "kl": 0.0}
        if prepared_m is not None:
            stats.update({"loss/mirror": 0.0, "loss/value_mirrored": 0.0})
        n_up = 0
        # critic warm-up (PPOConfig.critic_warmup): the value losses only, so the actor, its
        # std and its Adam moments stay as they are, and the KL rule holds the learning rate
        critics_only = self.iteration < cfg.critic_warmup
        kl_target = self.kl_target()
        for _ in range(cfg.epochs):
            perm = torch.randperm(M, device=self.device)
            for i in range(cfg.minibatches):
                idx = perm[i * mb:(i + 1) * mb]
                # env-group flag travels with its row; the history only feeds E_s, whose
                # latent is already in `prepared` (and `update_student` takes the full batch)
                o = {k: v[idx] for k, v in prepared.items() if k != "history"}
                surrogate, value_loss, entropy, kl = self._losses(
                    o, actions[idx], old_logp[idx], old_mean[idx], old_std[idx], adv[idx],
                    old_values[idx], returns[idx])
                if cfg.adaptive_lr and not critics_only:   # kl carries no gradient (minibatch_losses)
                    if kl > 2 * kl_target:
                        self.lr = max(cfg.lr_min, self.lr / 1.5)
                    elif kl < kl_target / 2:
                        self.lr = min(cfg.lr_max, self.lr * 1.5)
                    for g in self.optimizer.param_groups:
                        g["lr"] = self.lr
                if critics_only:
                    loss = cfg.value_coef * value_loss
                else:
                    loss = surrogate + cfg.value_coef * value_loss - cfg.entropy_coef * entropy
                if prepared_m is not None:
                    o_m = {k: v[idx] for k, v in prepared_m.items() if k != "history"}
                    mirror_loss, value_loss_m = self._mirror(o, o_m, old_values[idx], returns[idx])
                    if not critics_only:
                        loss = loss + cfg.symmetry_coef * mirror_loss
                    loss = loss + cfg.value_coef * value_loss_m
                    stats["loss/mirror"] += mirror_loss.item()
                    stats["loss/value_mirrored"] += value_loss_m.item()
                aux = None if critics_only else self.auxiliary_loss()
                if aux is not None:
                    loss = loss + aux
                    stats["loss/auxiliary"] = stats.get("loss/auxiliary", 0.0) + aux.item()
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                # clip the RL parameters only: E_s keeps gradients of its own MSE step
                torch.nn.utils.clip_grad_norm_(self.rl_params, cfg.max_grad_norm)
                self.optimizer.step()
                if cfg.max_std is not None:    # projection, not a clamp in the forward pass
                    with torch.no_grad():
                        self.policy.log_std.clamp_(max=math.log(cfg.max_std))
                stats["loss/surrogate"] += surrogate.item()
                stats["loss/value"] += value_loss.item()
                stats["loss/entropy"] += entropy.item()
                stats["kl"] += kl.item()
                n_up += 1
        stats = {k: v / n_up for k, v in stats.items()}
        if prepared_m is not None:   # E_s regresses the teacher latent on the mirrored inputs too
            prepared = {k: torch.cat([v, prepared_m[k]]) for k, v in prepared.items()}
        stats.update(self.update_student(prepared))
        stats["learning_rate"] = self.lr
        stats["kl_target"] = kl_target
        stats["policy_std"] = float(self.policy.std().mean().detach())
        return stats

    def auxiliary_loss(self):
        """Hook: a loss added to each minibatch's PPO loss (None: none)."""
        return None

    def kl_target(self) -> float:
        """Hook: the adaptive learning-rate rule's KL target for this update."""
        return self.cfg.desired_kl

    def minibatch_losses(self, o, actions, old_logp, old_mean, old_std, adv, old_values, returns):
        """-> surrogate, value loss (summed over critics), entropy, KL(old || new) of one minibatch."""
        cfg = self.cfg
        with self._autocast():
            mean, std, values = self.policy(o)
        mean, values = mean.float(), values.float()
        # diagonal Gaussian log-density and entropy, written out (no Distribution objects)
        logp = gaussian_logp(actions, mean, std)
        entropy = (0.5 + HALF_LOG_2PI + torch.log(std)).sum(-1).mean()
        with torch.no_grad():   # closed-form KL(old || new) of diagonal Gaussians
            kl = (torch.log(std / old_std) + (old_std ** 2 + (old_mean - mean) ** 2) / (2 * std ** 2)
                  - 0.5).sum(-1).mean()
        ratio = torch.exp(logp - old_logp)
        surrogate = -torch.min(ratio * adv, torch.clamp(ratio, 1 - cfg.clip, 1 + cfg.clip) * adv).mean()
        v_clip = old_values + torch.clamp(values - old_values, -cfg.clip, cfg.clip)
        value_loss = torch.max((values - returns) ** 2, (v_clip - returns) ** 2).mean(0).sum()
        return surrogate, value_loss, entropy, kl

    @torch.no_grad()
    def _reference_stats(self, prepared, actions, old_mean, old_logp):
        """The ratio's and the KL's reference (the rollout's mean and log-probability) moved by
        the rounding of the update's reduced-precision forward pass. bf16 matmuls give means
        ~0.005 off the float32 ones the rollout stored; read against the float32 reference that
        rounding is a KL of ~0.0025 per step (a quarter of desired_kl, measured late in a run),
        which held the adaptive learning rate down. The offset is measured on the current
        policy, float32 minus bf16, before any step; what else separates the rollout's values
        from the current ones (the normalizers' updates during the rollout) is kept."""
        o = {k: v for k, v in prepared.items() if k != "history"}
        mean32, std = self.policy.act_mean(o), self.policy.std()   # the actor only: no critics
        with self._autocast():
            mean16 = self.policy.act_mean(o).float()
        return (old_mean + (mean16 - mean32),
                old_logp + gaussian_logp(actions, mean16, std) - gaussian_logp(actions, mean32, std))

    def mirror_losses(self, o, o_m, old_values, returns):
        """The symmetry terms of one minibatch (o: prepared inputs, o_m: their mirror images):
          L_mirror = E |mu(mirror o) - mirror mu(o)|^2   (Mittal et al. 2024's mirror loss)
          L_V,m    = L_V of V(mirror o), same returns and clip reference V_old(o) (the value is
                     mirror-invariant; unclipped, the mirrored values outran the clipped ones)
        The mirrored samples do not enter the surrogate: a mirrored action is a sample of the
        mirror of pi_old(.|o), which is pi_old(.|mirror o) only for a symmetric policy; with the
        warm start's asymmetric one their importance ratios ran away (surrogate 1e13, NaN by
        iteration 101). The mirror loss carries every policy-gradient step over to the mirror
        states instead."""
        with self._autocast():
            mean = self.policy.act_mean(o)
            mean_m, _, values_m = self.policy(o_m)
        mirror = ((mean_m.float() - self.mirrored("action", mean.float())) ** 2).sum(-1).mean()
        values_m = values_m.float()
        v_clip = old_values + torch.clamp(values_m - old_values, -self.cfg.clip, self.cfg.clip)
        value_loss = torch.max((values_m - returns) ** 2, (v_clip - returns) ** 2).mean(0).sum()
        return mirror, value_loss

    def _autocast(self):
        if self.cfg.update_precision == "bfloat16":
            return torch.autocast(self.device.type, dtype=torch.bfloat16)
        return contextlib.nullcontext()

    def update_student(self, obs):
        """Algorithm 1's last step: E_s regresses the detached teacher latent, all samples.
        obs: the update's inputs (raw or `ActorCritic.prepare`d)."""
        if self.student_optimizer is None:
            return {}
        cfg, M = self.cfg, obs["policy"].shape[0]
        mb = M // cfg.minibatches
        total, n = 0.0, 0
        with torch.no_grad():   # targets: the detached teacher latents, computed once
            z_target = self.policy.teacher_encoder(self.policy._n(obs, "teacher"))
            history = self.policy._history(obs)
        for _ in range(cfg.student_epochs):
            perm = torch.randperm(M, device=self.device)
            for i in range(cfg.minibatches):
                idx = perm[i * mb:(i + 1) * mb]
                with self._autocast():
                    z_s = self.policy.student_encoder(history[idx])
                loss = ((z_s.float() - z_target[idx]) ** 2).mean()
                self.student_optimizer.zero_grad(set_to_none=True)
                loss.backward()
                self.student_optimizer.step()
                total += loss.item()
                n += 1
        return {"loss/student_mse": total / n}

    # -- loop ---------------------------------------------------------------------------------
    def iterate(self):
        t0 = time.time()
        b = self.collect()
        t1 = time.time()
        self.compute_advantages(b)
        stats = self.update(b)
        t2 = time.time()
        self.iteration += 1
        stats.update(self._iteration_stats(b))
        if self.episode_returns:
            recent = self.episode_returns[-100:]
            stats["episode/return_mean"] = float(np.mean(recent))
            stats["episode/length_mean"] = float(np.mean(self.episode_lengths[-100:]))
        stats.update({"time/collection": t1 - t0, "time/update": t2 - t1,
                      "steps_per_s": b["dones"].numel() / (t2 - t0), "total_steps": self.total_steps,
                      "reward/mean_step": float(b["rewards"].sum(-1).mean())})
        return stats

    def _iteration_stats(self, b):
        return {}

    def learn(self, total_env_steps: int, callback=None):
        if total_env_steps < 0:
            raise ValueError(f"total_env_steps {total_env_steps} is not valid; valid: >= 0")
        per_iter = self.cfg.num_steps * self.num_envs
        for _ in range(math.ceil(total_env_steps / per_iter)):
            stats = self.iterate()
            if callback is not None:
                callback(self, stats)
        return self

    # -- checkpoints -------------------------------------------------------------------------
    def state_dict(self):
        return {"policy": self.policy.state_dict(), "optimizer": self.optimizer.state_dict(),
                "student_optimizer": self.student_optimizer.state_dict() if self.student_optimizer else None,
                "lr": self.lr, "iteration": self.iteration, "total_steps": self.total_steps,
                "ppo_config": asdict(self.cfg), "torch_rng": torch.get_rng_state(),
                # the logged episode/return_mean and length_mean: without the running episodes'
                # sums a resumed run's log read partial episodes (length 12 where the run had 289)
                "episode_log": {"return": self._ep_return.tolist(), "length": self._ep_length.tolist(),
                                "returns": self.episode_returns[-100:], "lengths": self.episode_lengths[-100:]}}

    @torch.no_grad()
    def _source_latent_mean(self, d):
        """E[z] of a teacher-student source over this env's current teacher observations."""
        src, cfg = d["policy"], d["ppo_config"]
        if "teacher" not in self.obs:
            return torch.zeros(int(cfg["latent_dim"]))
        enc = mlp(self.dims["teacher"], NETWORK_PRESETS[cfg["network"]][1], int(cfg["latent_dim"]))
        enc.load_state_dict(_sub_state(src, "teacher_encoder."))
        x = self.obs["teacher"].cpu()
        if "norm.teacher.mean" in src:
            norm = Normalizer(self.dims["teacher"])
            norm.load_state_dict(_sub_state(src, "norm.teacher."))
            x = norm(x)
        return enc(x).mean(0)

    def _source_critic_mean(self, src):
        """E[s_t] over this env's current critic states, normalized as the source's critics saw it."""
        x = self.obs["critic"].cpu()
        if "norm.critic.mean" in src:
            norm = Normalizer(self.dims["critic"])
            norm.load_state_dict(_sub_state(src, "norm.critic."))
            x = norm(x)
        return x.mean(0)

    def load_state_dict(self, d, weights_only_policy: bool = False):
        if weights_only_policy:
            # warm start: every matching tensor is taken (a critic state with new trailing inputs
            # is widened first); critics the source lacks (e.g. the cost critics when starting
            # from `walk_pretrain`) keep their fresh initialization
            own = self.policy.state_dict()
            src = d["policy"]
            if not self.policy.ts and "teacher_encoder.0.weight" in src:
                src = drop_latent_inputs(src, int(d["ppo_config"]["latent_dim"]), self._source_latent_mean(d))
            if not self.policy.has_critic_obs and "critic" in self.obs:   # a standard actor-critic's critics
                src = drop_critic_inputs(src, self._source_critic_mean(src))
            src = widen_critic_inputs(src, own, self.policy.latent)
            take = {k: v for k, v in src.items() if k in own and own[k].shape == v.shape}
            own.update(take)
            self.policy.load_state_dict(own)
            self.warm_start_missing = sorted(set(own) - set(take))
            return
        self.policy.load_state_dict(d["policy"])
        self.optimizer.load_state_dict(d["optimizer"])
        if self.student_optimizer is not None and d.get("student_optimizer"):
            self.student_optimizer.load_state_dict(d["student_optimizer"])
        self.lr = float(d["lr"])
        for g in self.optimizer.param_groups:
            g["lr"] = self.lr
        self.iteration, self.total_steps = int(d["iteration"]), int(d["total_steps"])
        torch.set_rng_state(d["torch_rng"])
        if "episode_log" in d:   # checkpoints from before it: the log's episode means restart
            log = d["episode_log"]
            self._ep_return = np.asarray(log["return"], dtype=np.float64)
            self._ep_length = np.asarray(log["length"], dtype=np.int64)
            self.episode_returns = [float(x) for x in log["returns"]]
            self.episode_lengths = [int(x) for x in log["lengths"]]


def _sub_state(state: dict, prefix: str) -> dict:
    """The entries of a state dict under `prefix`, with the prefix taken off (a submodule's)."""
    return {k[len(prefix):]: v for k, v in state.items() if k.startswith(prefix)}
