"""Networks: MLPs, the Gaussian policy head, the teacher/student actor-critic."""
from __future__ import annotations

import torch
from torch import nn


def mlp(inp: int, hidden, out: int) -> nn.Sequential:
    layers, d = [], inp
    for h in hidden:
        layers += [nn.Linear(d, h), nn.ELU()]
        d = h
    layers.append(nn.Linear(d, out))
    return nn.Sequential(*layers)


class Normalizer(nn.Module):
    """Empirical mean/variance normalization (running, count-weighted; Chan's update)."""

    def __init__(self, dim: int, eps: float = 1e-2, clip: float = 5.0):
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("var", torch.ones(dim))
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))
        self.eps, self.clip = eps, clip

    @torch.no_grad()
    def update(self, x: torch.Tensor):
        n = x.shape[0]
        if n == 0:
            return
        m, v = x.mean(0), x.var(0, unbiased=False)
        tot = self.count + n
        delta = m - self.mean
        w = float(n / tot)
        self.mean += delta * w
        self.var = self.var * (1 - w) + v * w + delta ** 2 * w * (1 - w)
        self.count = tot

    def forward(self, x):
        return torch.clamp((x - self.mean) / torch.sqrt(self.var + self.eps), -self.clip, self.clip)


def _first_layer_weights(state: dict, heads: tuple) -> list:
    """The keys of the input layers' weights of the MLPs named by `heads` (e.g. "actor.")."""
    return [k for k in state if k.endswith(".0.weight") and k.startswith(heads)]


def drop_latent_inputs(state: dict, latent_dim: int, z_mean: torch.Tensor) -> dict:
    """The weights of a teacher-student ActorCritic for the same network without the latent
    (`no_teacher_student`), so that the ablation can start from the same checkpoint: the first
    layer of the actor and of each critic loses its z columns (z comes first in their inputs)
    and takes their mean contribution W_z E[z] into its bias, so each unit starts from the
    input it saw on average. The encoders are left out."""
    out = {k: v for k, v in state.items() if not k.startswith(("teacher_encoder.", "student_encoder."))}
    for f in (k[:-len(".weight")] for k in _first_layer_weights(state, ("actor.", "critic.", "critics."))):
        w, b = state[f + ".weight"], state[f + ".bias"]
        out[f + ".weight"] = w[:, latent_dim:].clone()
        out[f + ".bias"] = b + w[:, :latent_dim] @ z_mean.to(w.dtype)
    return out


def drop_critic_inputs(state: dict, c_mean: torch.Tensor) -> dict:
    """The weights of an ActorCritic without a latent for critics that see o_t only
    (`privileged_critic=False`), from one whose critics also saw s_t (inputs [s_t, o_t]): each
    critic's first layer loses its s_t columns and takes their mean contribution W_s E[s_t] into
    its bias, as `drop_latent_inputs` does for z. c_mean: E[s_t] as the source's critics saw it
    (normalized). Other entries are returned as they are."""
    firsts = _first_layer_weights(state, ("critic.", "critics."))
    width = len(c_mean)
    if not firsts or "actor.0.weight" not in state or \
            state[firsts[0]].shape[1] != width + state["actor.0.weight"].shape[1]:
        return state
    out = {k: v for k, v in state.items() if not k.startswith("norm.critic.")}
    for f in (k[:-len(".weight")] for k in firsts):
        w, b = state[f + ".weight"], state[f + ".bias"]
        out[f + ".weight"] = w[:, width:].clone()
        out[f + ".bias"] = b + w[:, :width] @ c_mean.to(w.dtype)
    return out


def widen_critic_inputs(state: dict, own: dict, latent_dim: int) -> dict:
    """The weights of an ActorCritic whose critic state s_t gained trailing inputs (e.g. the
    assist wrench with `assist_observed="critic"`), from one trained without them: each
    critic's first layer (inputs [z, s_t, o_t]) gets zero columns for the new s_t entries and
    s_t's normalizer (where there is one) its own defaults there, so the critics compute the
    source's values and the new inputs' weights learn from zero. The widths are read from the
    first layers (the actor's input [z, o_t] gives o_t's), so it works without normalizers too.
    Other entries are returned as they are."""
    firsts = [k for k in _first_layer_weights(state, ("critic.", "critics.")) if k in own]
    if not firsts or "actor.0.weight" not in state:
        return state
    grow = own[firsts[0]].shape[1] - state[firsts[0]].shape[1]
    if grow <= 0:
        return state
    out = dict(state)
    # [z, s_t, o_t]: the new s_t columns go in before o_t, whose width the actor's input shows
    cut = state[firsts[0]].shape[1] - (state["actor.0.weight"].shape[1] - latent_dim)
    for k in firsts:
        w = state[k]
        out[k] = torch.cat([w[:, :cut], torch.zeros(w.shape[0], grow, dtype=w.dtype), w[:, cut:]], 1)
    if "norm.critic.mean" in state and "norm.critic.mean" in own:
        old = state["norm.critic.mean"].shape[0]
        for k in ("norm.critic.mean", "norm.critic.var"):
            wide = own[k].clone()
            wide[:old] = state[k]
            out[k] = wide
    return out


class ActorCritic(nn.Module):
    """Actor on [z, o_t]; critics on [z detached, s_t, o_t]; z from the teacher encoder E_t
    (x_t) for teacher envs and the student encoder E_s (history) for student envs, routed by
    each sample's env-group flag `is_student`.

    Without teacher-student the actor sees o_t only and the critics o_t (+ s_t if given and
    privileged_critic).
    `num_values` critics share inputs: reward critic(s) first, then one per cost."""

    def __init__(self, dims: dict, action_dim: int, hidden, enc_hidden, num_values: int,
                 teacher_student: bool, latent_dim: int, init_std: float, min_std: float,
                 normalize: bool, shared_critic: bool = False, privileged_critic: bool = True):
        super().__init__()
        self.ts = teacher_student and "teacher" in dims
        self.has_critic_obs = privileged_critic and "critic" in dims
        self.latent = latent_dim if self.ts else 0
        self.norm = nn.ModuleDict({k: (Normalizer(d) if normalize else nn.Identity())
                                   for k, d in dims.items() if k != "history"})
        self.normalize = normalize
        self.history_len = dims.get("history", 0) // dims["policy"] if "history" in dims else 0
        if self.ts:
            self.teacher_encoder = mlp(dims["teacher"], enc_hidden, latent_dim)
            self.student_encoder = mlp(dims["history"], enc_hidden, latent_dim)
        self.actor = mlp(self.latent + dims["policy"], hidden, action_dim)
        critic_in = self.latent + dims["policy"] + (dims["critic"] if self.has_critic_obs else 0)
        self.shared_critic = shared_critic and num_values > 1
        if self.shared_critic:
            # one trunk, one linear value head per critic (reward, C1, C2): a third of the
            # critic FLOPs, which are ~3/4 of the update on a CPU
            self.critic = mlp(critic_in, hidden, num_values)
        else:
            self.critics = nn.ModuleList([mlp(critic_in, hidden, 1) for _ in range(num_values)])
        self.log_std = nn.Parameter(torch.full((action_dim,), float(init_std)).log())
        self.min_log_std = float(torch.tensor(min_std).log())

    # -- inputs ---------------------------------------------------------------------------
    def update_normalizers(self, obs: dict):
        if not self.normalize:
            return
        for k, m in self.norm.items():
            m.update(obs[k])

    def _n(self, obs, k):
        if "_prepared" in obs:
            return obs[k]
        return self.norm[k](obs[k])

    @torch.no_grad()
    def prepare(self, obs: dict) -> dict:
        """The parts of the inputs that are constant during a PPO update, computed once:
        normalized groups and history (the normalizers only change during collection) and the
        student latent (E_s is detached from the RL loss and trained after the PPO epochs).
        The "_prepared" marker is a per-row tensor so that it survives minibatch indexing."""
        out = {k: (v if k == "is_student" else self._history(obs) if k == "history" else self.norm[k](v))
               for k, v in obs.items()}
        if self.ts:
            out["z_student"] = self.student_encoder(out["history"])
        out["_prepared"] = torch.ones(len(obs["policy"]), dtype=torch.bool)
        return out

    def _history(self, obs):
        if "_prepared" in obs:
            return obs["history"]
        h = obs["history"]
        if not self.normalize:
            return h
        n = h.shape[0]
        return self.norm["policy"](h.view(n, self.history_len, -1)).view(n, -1)

    def latents(self, obs):
        """(z routed by group, z_teacher, z_student)."""
        z_t = self.teacher_encoder(self._n(obs, "teacher"))
        z_s = obs["z_student"] if "z_student" in obs else self.student_encoder(self._history(obs))
        student = obs["is_student"].unsqueeze(-1)
        # students act on their own latent, detached from the RL loss (E_s learns by MSE only)
        z = torch.where(student, z_s.detach(), z_t)
        return z, z_t, z_s

    def actor_input(self, obs):
        o = self._n(obs, "policy")
        if not self.ts:
            return o, None
        z, _, _ = self.latents(obs)
        return torch.cat([z, o], -1), z

    def std(self):
        return torch.exp(torch.clamp(self.log_std, min=self.min_log_std, max=2.0))

    def forward(self, obs):
        """Action mean, std, values (N, num_values)."""
        a_in, z = self.actor_input(obs)
        mean = self.actor(a_in)
        parts = [] if z is None else [z.detach()]
        if self.has_critic_obs:
            parts.append(self._n(obs, "critic"))
        parts.append(self._n(obs, "policy"))
        c_in = torch.cat(parts, -1)
        values = self.critic(c_in) if self.shared_critic else torch.cat([c(c_in) for c in self.critics], -1)
        return mean, self.std().expand_as(mean), values

    def act_mean(self, obs):
        """Deterministic action (no critics evaluated)."""
        return self.actor(self.actor_input(obs)[0])

    def values(self, obs):
        return self.forward(obs)[2]

    def act_student(self, policy_obs, history):
        """Deployable policy: proprioception + history only (the student path)."""
        o = self.norm["policy"](policy_obs) if self.normalize else policy_obs
        if not self.ts:
            return self.actor(o)
        n = history.shape[0]
        h = self.norm["policy"](history.view(n, self.history_len, -1)).view(n, -1) if self.normalize else history
        return self.actor(torch.cat([self.student_encoder(h), o], -1))


class StudentPolicy(nn.Module):
    """Export wrapper: (o_t, history) -> action mean."""

    def __init__(self, ac: ActorCritic):
        super().__init__()
        self.ac = ac

    def forward(self, policy_obs, history):
        return self.ac.act_student(policy_obs, history)
