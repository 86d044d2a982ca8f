import dataclasses
import math
import pickle

import numpy as np
import pytest
import torch

import baselines
from ftsr_bench import checkpoint
from ftsr_bench.learn.config import PPOConfig, cpu_bf16_matmul
from ftsr_bench.learn.ppo import gae, standardize


def test_gae_against_reference_loop():
    rng = np.random.default_rng(0)
    T, N, gamma, lam = 30, 5, 0.99, 0.95
    r = rng.normal(size=(T, N))
    v = rng.normal(size=(T, N))
    nv = rng.normal(size=(T, N))
    term = rng.random((T, N)) < 0.1
    trunc = (rng.random((T, N)) < 0.1) & ~term
    v_final = rng.normal(size=(T, N))
    # time-out bootstrapping as the learner applies it
    r_boot = r + gamma * v_final * trunc
    done = term | trunc
    adv, ret = gae(*(torch.tensor(x) for x in (r_boot, v, nv, done.astype(float))), gamma, lam)
    # plain reference: per env, episode by episode
    ref = np.zeros((T, N))
    for n in range(N):
        a = 0.0
        for t in reversed(range(T)):
            if term[t, n]:
                delta, a = r[t, n] - v[t, n], 0.0
            elif trunc[t, n]:
                delta, a = r[t, n] + gamma * v_final[t, n] - v[t, n], 0.0
            else:
                delta = r[t, n] + gamma * nv[t, n] - v[t, n]
            a = delta + gamma * lam * a
            ref[t, n] = a
    assert np.allclose(adv.numpy(), ref)
    assert np.allclose(ret.numpy(), ref + v)


def _small_learner(method="ftsr_paper", num_envs=8, seed=0, **ppo):
    from ftsr_bench.train import build, configs_for
    m = baselines.get(method)
    task_cfg, ppo_cfg = configs_for(m, "wheeled_biped", "mujoco", "flat", num_envs, 10, seed)
    ppo_cfg = dataclasses.replace(ppo_cfg, num_steps=8, **ppo)
    return build(m, task_cfg, ppo_cfg, seed)


def test_kl_target_drops_while_the_help_is_off():
    """desired_kl_unassisted: the adaptive-KL rule's target once s = 0. Two learners alike but
    for it (desired_kl 1.0), both past t_tag (s = 0): with the tiny unassisted target the
    update's KL is above twice it and the learning rate falls; without it, it rises."""
    env, a = _small_learner(seed=4, desired_kl=1.0, desired_kl_unassisted=1e-4)
    assert a.task.force_scale == 1.0 and a.kl_target() == 1.0   # help on: desired_kl
    env_b, b = _small_learner(seed=4, desired_kl=1.0)
    for learner in (a, b):
        learner.iteration = 10 ** 6          # the time schedule s = clip(1 - it / t_tag) at 0
        learner.task.iteration = learner.iteration
    assert a.task.force_scale == 0.0 and a.kl_target() == 1e-4 and b.kl_target() == 1.0
    lr0 = a.lr
    sa, sb = a.iterate(), b.iterate()
    assert sa["kl_target"] == 1e-4 and sb["kl_target"] == 1.0
    assert sa["learning_rate"] < lr0 < sb["learning_rate"], (sa["learning_rate"], lr0, sb["learning_rate"])
    env.close()
    env_b.close()


def test_mixed_advantage_formula():
    env, ftsr = _small_learner()
    g = ftsr.cfg.gamma
    T, N = 3, 4
    rng = np.random.default_rng(1)
    b = {"adv_r": torch.tensor(rng.normal(size=(T, N, 1))), "adv_c": torch.tensor(rng.normal(size=(T, N, 2))),
         "ret_c": torch.tensor(rng.uniform(0, 50, size=(T, N, 2))), "costs": torch.ones(T, N, 2)}
    got = ftsr.combine_advantages(b)
    ar, ac, jc = b["adv_r"][..., 0].numpy(), b["adv_c"].numpy(), b["ret_c"].numpy()
    std = lambda x: (x - x.mean()) / (x.std(ddof=1) + 1e-8)  # noqa: E731
    want = std(ar) - sum(0.01 * (jc[..., i] + std(ac[..., i]) / (1 - g)) for i in range(2))
    assert np.allclose(got.numpy(), want)
    # after t_tag the costs are zero: A_bar = std(A_r)
    b["costs"] = torch.zeros(T, N, 2)
    assert np.allclose(ftsr.combine_advantages(b).numpy(), std(ar))
    assert ftsr.num_costs == 2 and ftsr.policy(ftsr.obs)[2].shape[1] == 3   # reward + C1 + C2 values


def test_routing_gradients_and_student_mse():
    env, ftsr = _small_learner()
    b = ftsr.collect()
    obs = {k: v.reshape(-1, *v.shape[2:]) for k, v in b["obs"].items()}
    assert obs["is_student"].sum() == 2 * 8     # 1/4 of 8 envs, 8 steps, by env group
    # shuffle rows: the env-group flag travels with its row
    perm = torch.randperm(obs["policy"].shape[0])
    o = {k: v[perm] for k, v in obs.items()}
    ac = ftsr.policy
    ac.zero_grad()
    mean, std, values = ac(o)
    (mean.sum() + values.sum()).backward()          # any RL loss
    assert ac.teacher_encoder[0].weight.grad.abs().sum() > 0
    assert ac.student_encoder[0].weight.grad is None or ac.student_encoder[0].weight.grad.abs().sum() == 0
    # critic receives a detached latent: values alone give E_t no gradient
    ac.zero_grad()
    ac(o)[2].sum().backward()
    assert ac.teacher_encoder[0].weight.grad is None or ac.teacher_encoder[0].weight.grad.abs().sum() == 0
    # students act on the student latent
    z, z_t, z_s = ac.latents(o)
    st = o["is_student"]
    assert torch.allclose(z[st], z_s[st]) and torch.allclose(z[~st], z_t[~st])
    # E_s regresses the detached teacher latent: the MSE falls on fixed data
    losses = [ftsr.update_student(obs)["loss/student_mse"] for _ in range(6)]
    assert losses[-1] < 0.5 * losses[0]


@pytest.mark.parametrize("evaluate_between", [False, True])
def test_resume_is_bit_exact(tmp_path, evaluate_between):
    """A resumed learner repeats the next iteration bit for bit; with `evaluate_between` the
    original also runs a periodic evaluation (`--eval-every`) before it, which must not change it."""
    from ftsr_bench.train import PeriodicEval, save_checkpoint
    env, a = _small_learner(seed=3)
    a.iterate()
    m = baselines.get("ftsr_paper")
    save_checkpoint(a, m, env.cfg, a.cfg, tmp_path / "c.pt")
    if evaluate_between:
        row, = PeriodicEval(tmp_path, m, env.cfg, 4, 5, "flat", False, a.iteration)(a, 0.0)
        # one iteration from scratch: no episode gets up, so no motion metrics (over successes only)
        assert row["success_rate"] == 0.0 and row["e_smth"] == row["e_feet"] == ""
    s1 = a.iterate()
    w1 = {k: v.clone() for k, v in a.policy.state_dict().items()}
    d, task_cfg, ppo_cfg = checkpoint.load(tmp_path / "c.pt")
    from ftsr_bench.train import build, restore
    env2, b = build(m, task_cfg, ppo_cfg, 99)    # a different seed: everything must come from the file
    restore(env2, b, d)
    s2 = b.iterate()
    for k, v in b.policy.state_dict().items():
        assert torch.equal(v, w1[k]), k
    for k in ("loss/surrogate", "loss/value", "height/mean", "reward/mean_step"):
        assert s1[k] == s2[k], k
    # the log's running episode sums too (they were not saved: a resumed log read partial episodes)
    assert a._ep_length.min() > a.cfg.num_steps and np.array_equal(b._ep_length, a._ep_length)
    assert np.array_equal(b._ep_return, a._ep_return) and b.episode_returns == a.episode_returns


def test_tampered_and_foreign_checkpoints_refused(tmp_path):
    env, a = _small_learner()
    from ftsr_bench.train import save_checkpoint
    p = tmp_path / "c.pt"
    save_checkpoint(a, baselines.get("ftsr_paper"), env.cfg, a.cfg, p)
    checkpoint.load(p)   # fine
    raw = bytearray(p.read_bytes())
    raw[len(raw) // 2: len(raw) // 2 + 64] = b"\x00" * 64
    bad = tmp_path / "bad.pt"
    bad.write_bytes(bytes(raw))
    with pytest.raises(checkpoint.CheckpointError, match="corrupt"):
        checkpoint.load(bad)

    class Evil:
        def __reduce__(self):
            return (print, ("pwned",))
    evil = tmp_path / "evil.pt"
    torch.save({"format": "ftsr-bench/1", "x": Evil()}, evil)
    # the unpickler's reason, without torch's advice to allow the global
    refused = r"\(the safe unpickler refused it: Unsupported global: GLOBAL print was not an allowed global by default\.\)$"
    with pytest.raises(checkpoint.CheckpointError, match=refused):
        checkpoint.load(evil)
    foreign = tmp_path / "foreign.pt"
    torch.save({"model": torch.zeros(3)}, foreign)
    with pytest.raises(checkpoint.CheckpointError, match="not an ftsr-bench checkpoint"):
        checkpoint.load(foreign)
    plain = tmp_path / "plain.pkl"
    plain.write_bytes(pickle.dumps([1, 2, 3]))
    with pytest.raises(checkpoint.CheckpointError):
        checkpoint.load(plain)


def test_numpy_scalars_in_a_state_are_saved_as_python_numbers_and_older_files_still_load(tmp_path):
    """torch.load(weights_only=True) refuses numpy scalars; a per-pose run once saved its help
    averages as np.float64 and none of its checkpoints could be read. save() now writes them as
    Python numbers, and load() still reads a file written before that (the float reconstructor
    allowlisted, nothing else: the foreign-code case above stays refused)."""
    import hashlib
    import io
    env, a = _small_learner()
    state = {"policy": a.policy.state_dict(), "iteration": np.int64(7),
             "task": {"ema": np.float64(0.25), "counts": [np.int64(3), np.float32(1.5)], "none": None}}
    p = tmp_path / "c.pt"
    checkpoint.save(p, "ftsr", env.cfg, a.cfg, state, extra={"x": np.float64(2.0)})
    d, _, _ = checkpoint.load(p)
    t = d["state"]["task"]
    assert type(t["ema"]) is float and t["ema"] == 0.25 and type(d["state"]["iteration"]) is int
    assert [type(v) for v in t["counts"]] == [int, float] and t["none"] is None
    assert type(d["extra"]["x"]) is float
    assert torch.equal(d["state"]["policy"]["log_std"], a.policy.state_dict()["log_std"])
    # a file as save() wrote it before: the numpy scalar inside the payload
    old = {"format": checkpoint.FORMAT, "method": "ftsr", "task_config": checkpoint._plain(env.cfg),
           "ppo_config": checkpoint._plain(a.cfg), "extra": {},
           "state": {"iteration": 7, "task": {"ema": np.float64(0.25)}}}
    buf = io.BytesIO()
    torch.save(old, buf)
    legacy = tmp_path / "legacy.pt"
    torch.save({"format": checkpoint.FORMAT, "sha256": hashlib.sha256(buf.getvalue()).hexdigest(),
                "payload": buf.getvalue()}, legacy)
    with pytest.raises(Exception):            # what the allowlist is there for
        torch.load(io.BytesIO(buf.getvalue()), weights_only=True)
    assert float(checkpoint.load(legacy)[0]["state"]["task"]["ema"]) == 0.25


@pytest.mark.parametrize("task_change", [{}, {"assist_observed": "critic"}, {"history": 3}])
def test_a_checkpoint_rebuilds_the_network_it_was_saved_from(tmp_path, task_change):
    """`policy_from_checkpoint` (eval, export, the scripts) sizes the networks from the saved
    configuration by the task's own observation sizes: a checkpoint trained with the help in the
    critic state (six more critic slots) once could not be evaluated at all."""
    from ftsr_bench.evaluate import policy_from_checkpoint
    from ftsr_bench.train import build, configs_for, save_checkpoint
    m = baselines.get("ftsr_paper")
    task_cfg, ppo_cfg = configs_for(m, "wheeled_biped", "mujoco", "flat", 4, 10, 0)
    task_cfg = dataclasses.replace(task_cfg, **task_change)
    env, a = build(m, task_cfg, dataclasses.replace(ppo_cfg, num_steps=4), 0)
    a.iterate()
    save_checkpoint(a, m, env.cfg, a.cfg, tmp_path / "c.pt")
    ac, _, _, _ = policy_from_checkpoint(tmp_path / "c.pt")
    for k, v in a.policy.state_dict().items():
        assert torch.equal(ac.state_dict()[k], v), k
    obs = {k: torch.as_tensor(v, dtype=torch.float32) for k, v in env.task.obs.items()}
    obs["is_student"] = torch.ones(4, dtype=torch.bool)
    with torch.no_grad():
        assert torch.equal(ac.act_mean(obs), a.policy.act_mean(obs))


def test_std_cannot_go_negative_or_underflow():
    env, a = _small_learner()
    with torch.no_grad():
        a.policy.log_std.fill_(-50.0)
    assert torch.all(a.policy.std() >= a.cfg.min_std - 1e-7)


def test_max_std_projects_the_std_after_each_step_and_none_leaves_it():
    """With max_std the policy std is projected onto the cap after every optimizer step (a
    log std of log 0.5 is at 0.3 after one update, or a little below where a step lowered it
    past the cap); without it one update (Adam, lr 1e-3, a few minibatch steps) moves the log
    std by hundredths, nowhere near 0.3."""
    for cap, check in ((0.3, lambda s: bool(torch.all(s <= 0.3 + 1e-6) and torch.all(s > 0.29))),
                       (None, lambda s: bool(torch.all(s > 0.45)))):
        env, a = _small_learner(max_std=cap)
        with torch.no_grad():
            a.policy.log_std.fill_(math.log(0.5))
        b = a.collect()
        a.compute_advantages(b)
        stats = a.update(b)
        assert check(a.policy.std().detach()), (cap, a.policy.std())
        assert stats["policy_std"] == pytest.approx(float(a.policy.std().detach().mean()))
    with pytest.raises(ValueError, match="max_std"):
        PPOConfig(max_std=0.01)


def test_epochs_set_the_optimizer_steps_of_one_update():
    """PPOConfig.epochs x minibatches Adam steps on the RL parameters per update and
    student_epochs x minibatches on the student encoder (`--ppo-epochs`, `--student-epochs`)."""
    for epochs, student_epochs in ((5, 5), (2, 3)):
        env, a = _small_learner(epochs=epochs, student_epochs=student_epochs)
        b = a.collect()
        a.compute_advantages(b)
        a.update(b)
        steps = {int(st["step"]) for st in a.optimizer.state.values()}
        student_steps = {int(st["step"]) for st in a.student_optimizer.state.values()}
        assert steps == {epochs * a.cfg.minibatches}, (epochs, steps)
        assert student_steps == {student_epochs * a.cfg.minibatches}, (student_epochs, student_steps)
        env.close()


def test_critic_warmup_fits_the_critics_and_holds_the_actor():
    """PPOConfig.critic_warmup: for that many iterations the update steps the critics only (the
    actor, its std and the learning rate as they were, no Adam state on the actor), and from
    then on the actor learns (the flag's mapping: tests/test_cli.py)."""
    env, a = _small_learner(critic_warmup=2)
    pol = a.policy
    # the teacher encoder feeds the actor; the critics see its latent detached
    actor_params = list(pol.actor.parameters()) + list(pol.teacher_encoder.parameters()) + [pol.log_std]
    critic_params = list(pol.critic.parameters() if pol.shared_critic else pol.critics.parameters())
    snap = lambda ps: [p.detach().clone() for p in ps]  # noqa: E731
    lr0 = a.lr
    for it in range(3):
        actor0, critic0 = snap(actor_params), snap(critic_params)
        stats = a.iterate()
        actor_moved = any(not torch.equal(p0, p) for p0, p in zip(actor0, actor_params))
        critic_moved = any(not torch.equal(p0, p) for p0, p in zip(critic0, critic_params))
        assert critic_moved, it
        if it < 2:
            # (the KL is not 0: the observation normalizer moved during the collection)
            assert not actor_moved and a.lr == lr0, (it, a.lr)
            assert all(p not in a.optimizer.state for p in actor_params), it
        else:
            assert actor_moved and all(p in a.optimizer.state for p in actor_params), it
    env.close()
    with pytest.raises(ValueError, match="critic_warmup"):
        PPOConfig(critic_warmup=-1)


def test_bfloat16_update_matches_float32():
    """The bf16 update (autocast matmuls) takes nearly the same step as float32 on one batch."""
    env, a = _small_learner(epochs=1, minibatches=1)
    b = a.collect()
    a.compute_advantages(b)
    start = {k: v.clone() for k, v in a.policy.state_dict().items()}
    steps = {}
    for prec in ("float32", "bfloat16"):
        a.policy.load_state_dict(start)
        a.optimizer = torch.optim.Adam(a.rl_params, lr=1e-3)
        a.cfg = dataclasses.replace(a.cfg, update_precision=prec, adaptive_lr=False)
        stats = a.update(b)
        steps[prec] = (torch.cat([(a.policy.state_dict()[k] - start[k]).flatten().float()
                                  for k in start if k.startswith("actor.")]), stats["loss/value"])
    d32, d16 = steps["float32"][0], steps["bfloat16"][0]
    cos = torch.nn.functional.cosine_similarity(d32, d16, dim=0)
    assert d32.abs().max() > 0 and cos > 0.9, float(cos)
    assert steps["bfloat16"][1] == pytest.approx(steps["float32"][1], rel=0.05)
    with pytest.raises(ValueError, match="update_precision"):
        PPOConfig(update_precision="float16")


def test_cpu_bf16_matmul_reads_the_cpu_flags():
    """The bf16 warning's check: native bf16 needs AVX512-BF16 or AMX-BF16 among the flags;
    AVX-512 alone (the 2026-12-17 machine, 4x slower in bf16) is not enough."""
    skylake = "processor\t: 0\nflags\t\t: fpu sse avx2 avx512f avx512bw avx512vl\n"
    assert cpu_bf16_matmul(skylake) is False
    assert cpu_bf16_matmul(skylake.replace("avx512vl", "avx512vl avx512_bf16")) is True
    assert cpu_bf16_matmul(skylake.replace("avx512vl", "amx_bf16 amx_tile")) is True
    assert cpu_bf16_matmul("model name\t: Apple M2\n") is None   # no flags line: unknown


def test_bfloat16_update_reads_rounding_as_no_policy_change():
    """With the normalizers held during the rollout the policy has not changed before the
    first step, so the KL there (one minibatch, one epoch: the reported KL is the pre-step
    one) is zero with float32 and with a bf16 update alike, though bf16's rounding read against
    the rollout's float32 values is a KL of its own."""
    env, a = _small_learner(epochs=1, minibatches=1)
    with torch.no_grad():
        a.policy.log_std.fill_(math.log(0.1))   # a late-training std: rounding weighs 1 / std^2
    a.policy.update_normalizers = lambda obs: None
    b = a.collect()
    a.compute_advantages(b)
    start = {k: v.clone() for k, v in a.policy.state_dict().items()}
    T, N = b["dones"].shape
    prepared = a.policy.prepare({k: v.reshape(T * N, *v.shape[2:]) for k, v in b["obs"].items()})
    o = {k: v for k, v in prepared.items() if k != "history"}
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
        mean16, std, _ = a.policy(o)
    mean32 = b["mean"].reshape(T * N, -1)
    rounding_kl = float((((mean32 - mean16.float()) ** 2) / (2 * std ** 2)).sum(-1).mean())
    assert rounding_kl > 1e-6       # what the float32 reference alone would read
    for prec in ("float32", "bfloat16"):
        a.policy.load_state_dict(start)
        a.cfg = dataclasses.replace(a.cfg, update_precision=prec)
        assert a.update(b)["kl"] < 1e-9, prec


@pytest.mark.parametrize("normalize", [True, False])
def test_a_warm_start_into_a_wider_critic_state_computes_the_sources_values(normalize):
    """The critic state gains the wrench's six inputs (assist_observed="critic"): the warm start
    copies the source's first-layer columns and zeros the new ones, so on the first observation
    (the unactuated window: no wrench in either layout) the values are the source's, with or
    without observation normalizers."""
    from ftsr_bench.train import build, configs_for
    m = baselines.get("ftsr_paper")
    learners = {}
    for who in ("teacher", "critic"):
        t, p = configs_for(m, "wheeled_biped", "mujoco", "flat", 8, 10, 0, {"task.assist_observed": who})
        learners[who] = build(m, t, dataclasses.replace(p, normalize_obs=normalize), 0)[1]
    src, dst = learners["teacher"], learners["critic"]
    src.policy.update_normalizers(src.obs)
    dst.load_state_dict({"policy": src.policy.state_dict(), "ppo_config": dataclasses.asdict(src.cfg)},
                        weights_only_policy=True)
    assert dst.warm_start_missing == []
    assert dst.obs["critic"].shape[1] == src.obs["critic"].shape[1] + 6
    assert torch.all(src.obs["teacher"][:, -6:] == 0)
    with torch.no_grad():
        assert torch.allclose(dst.policy.values(dst.obs), src.policy.values(src.obs), atol=1e-6)
        w = dst.policy.state_dict()
        first = next(k for k in w if k.startswith("critic") and k.endswith("0.weight"))
        new = slice(dst.policy.latent + 191, dst.policy.latent + 197)   # inputs [z, s_t, o_t]
        assert torch.all(w[first][:, new] == 0) and torch.all(w[first][:, -31:] == src.policy.state_dict()[first][:, -31:])


def test_every_method_builds():
    for name in baselines.METHODS:
        env, learner = _small_learner(name, num_envs=4)
        stats = learner.iterate()
        assert np.isfinite(stats["loss/value"]), name
    assert set(baselines.METHODS) >= {"ftsr", "force_curriculum", "no_force_guidance", "force_0p02", "no_swr",
                                      "no_teacher_student", "rma_teacher", "host", "no_force"}


def test_config_validation():
    with pytest.raises(ValueError, match="network"):
        PPOConfig(network="huge")
    for name, value in (("num_steps", 24.5), ("epochs", True), ("minibatches", 4.0)):
        with pytest.raises(ValueError, match=rf"PPOConfig.{name} = {value!r} is not valid; valid: an integer"):
            PPOConfig(**{name: value})
    assert standardize(torch.tensor([1.0, 3.0])).tolist() == pytest.approx([-0.7071, 0.7071], abs=1e-3)


def _save_as_before(path, learner, task_cfg, fields):
    """Save a checkpoint as one written before the config `fields` existed (their keys left out)."""
    from ftsr_bench.train import save_checkpoint
    plain = checkpoint._plain
    def without(c):
        d = plain(c)
        return {k: v for k, v in d.items() if k not in fields} if isinstance(d, dict) else d
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(checkpoint, "_plain", without)
        save_checkpoint(learner, baselines.get("ftsr_paper"), task_cfg, learner.cfg, path)


def test_checkpoints_from_before_the_contact_rules_load_as_trained(tmp_path):
    """Checkpoints written before `friction_combine` / `restitution_combine` existed were trained
    with the robot's coefficients applied as is: they load as "robot"; newer ones keep theirs."""
    env, a = _small_learner()
    from ftsr_bench.train import save_checkpoint
    new = tmp_path / "new.pt"
    save_checkpoint(a, baselines.get("ftsr_paper"), env.cfg, a.cfg, new)
    assert checkpoint.load(new)[1].restitution_combine == "average"
    old = tmp_path / "old.pt"
    _save_as_before(old, a, env.cfg, ("friction_combine", "restitution_combine"))
    cfg = checkpoint.load(old)[1]
    assert (cfg.friction_combine, cfg.restitution_combine) == ("robot", "robot")


def test_a_checkpoint_trained_with_a_removed_learner_setting_is_refused_where_it_was_on(tmp_path):
    """A checkpoint whose PPOConfig holds a setting since removed (correlated exploration noise,
    docs/notebook/removed.md) loads where it was off and is refused, the key named, where on."""
    from ftsr_bench.learn.config import PPOConfig
    from ftsr_bench.train import save_checkpoint
    env, a = _small_learner()
    plain = checkpoint._plain
    for rho in (0.0, 0.9):
        def with_noise(c, rho=rho):
            d = plain(c)
            return {**d, "noise_correlation": rho} if isinstance(c, PPOConfig) else d
        path = tmp_path / f"rho{rho}.pt"
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(checkpoint, "_plain", with_noise)
            save_checkpoint(a, baselines.get("ftsr_paper"), env.cfg, a.cfg, path)
        if rho == 0.0:
            assert checkpoint.load(path)[2] == a.cfg
        else:
            with pytest.raises(checkpoint.CheckpointError, match="ppo.noise_correlation = 0.9, a mechanism removed"):
                checkpoint.load(path)
    env.close()


def test_checkpoints_keep_their_dr_ranges_and_older_ones_load_the_table(tmp_path):
    """`TaskConfig.dr` round-trips through a checkpoint (ranges back as tuples); a checkpoint
    written before the field existed loads the paper's table, which it was trained with."""
    import dataclasses
    from ftsr_bench.config import DomainRandomization
    env, a = _small_learner()
    from ftsr_bench.train import save_checkpoint
    narrow = DomainRandomization(friction=(0.8, 1.2), base_vel=0.0)
    path = tmp_path / "dr.pt"
    save_checkpoint(a, baselines.get("ftsr_paper"), dataclasses.replace(env.cfg, dr=narrow), a.cfg, path)
    assert checkpoint.load(path)[1].dr == narrow
    old = tmp_path / "old.pt"
    _save_as_before(old, a, dataclasses.replace(env.cfg, dr=narrow), ("dr",))
    assert checkpoint.load(old)[1].dr == DomainRandomization()


def test_compiled_update_computes_the_same_losses_and_gradients():
    """--compile-update runs the same minibatch math through torch.compile: on one collected
    batch the losses and the gradient of every parameter match the eager ones (fp32, 1e-5)."""
    env, a = _small_learner(compile_update=True)
    try:
        b = a.collect()
        a.compute_advantages(b)
        T, N = b["dones"].shape
        flat = lambda x: x.reshape(T * N, *x.shape[2:])  # noqa: E731
        o = {k: v for k, v in a.policy.prepare({k: flat(v) for k, v in b["obs"].items()}).items()
             if k != "history"}
        args = [flat(b[k]) for k in ("actions", "logp", "mean", "std", "advantages", "values", "returns")]
        out = {}
        for name, fn in (("eager", a.minibatch_losses), ("compiled", a._losses)):
            a.optimizer.zero_grad(set_to_none=True)
            surrogate, value_loss, entropy, kl = fn(o, *args)
            (surrogate + value_loss - 0.01 * entropy).backward()
            out[name] = ([float(x.detach()) for x in (surrogate, value_loss, entropy, kl)],
                         [p.grad.clone() for p in a.rl_params if p.grad is not None])
        assert a._losses is not a.minibatch_losses
        assert np.allclose(out["eager"][0], out["compiled"][0], rtol=1e-5, atol=1e-6), out
        assert len(out["eager"][1]) == len(out["compiled"][1]) > 0
        for g1, g2 in zip(out["eager"][1], out["compiled"][1]):
            assert torch.allclose(g1, g2, rtol=1e-4, atol=1e-6)
    finally:
        env.close()


def test_no_teacher_student_starts_from_a_teacher_student_checkpoint():
    """The asymmetric ablation continues the shared FTSR checkpoint: the latent columns of the first layers
    go and their mean contribution moves into the biases, so for any proprioception o the new
    actor gives what the source gave with z = E[z] (E over the env's teacher observations)."""
    _, src = _small_learner("ftsr")
    with torch.no_grad():   # a trained-looking source: non-trivial normalizers and weights
        for p in src.policy.parameters():
            p.add_(0.1 * torch.randn_like(p))
        src.policy.norm["teacher"].mean.normal_()
    _, dst = _small_learner("no_teacher_student_asym")
    assert not dst.policy.ts and src.policy.ts
    dst.load_state_dict(src.state_dict(), weights_only_policy=True)
    assert not any(k.startswith(("actor.", "critic")) for k in dst.warm_start_missing), dst.warm_start_missing
    with torch.no_grad():
        n = src.policy.norm
        z_mean = src.policy.teacher_encoder(n["teacher"](dst.obs["teacher"])).mean(0)
        assert z_mean.abs().max() > 1e-3
        o = n["policy"](torch.randn(16, src.dims["policy"]))
        z = z_mean.expand(16, -1)
        assert torch.allclose(dst.policy.actor(o), src.policy.actor(torch.cat([z, o], -1)), atol=1e-5)
        c = n["critic"](torch.randn(16, src.dims["critic"]))
        heads = lambda ac: [ac.critic] if ac.shared_critic else list(ac.critics)  # noqa: E731
        assert len(heads(dst.policy)) == len(heads(src.policy))
        for a, b in zip(heads(dst.policy), heads(src.policy)):
            assert torch.allclose(a(torch.cat([c, o], -1)), b(torch.cat([z, c, o], -1)), atol=1e-5)


def test_no_teacher_student_is_a_standard_actor_critic():
    """The paper's "w/o T-S": actor and critics see proprioception only, so the values do not
    move when the privileged critic state does; `no_teacher_student_asym` keeps the asymmetric
    critic (it did before this preset was split)."""
    env, a = _small_learner("no_teacher_student")
    env_b, b = _small_learner("no_teacher_student_asym")
    assert not a.policy.ts and not a.policy.has_critic_obs and b.policy.has_critic_obs
    first = lambda p: (p.critic if p.shared_critic else p.critics[0])[0].in_features   # noqa: E731
    assert first(a.policy) == a.dims["policy"] and first(b.policy) == b.dims["policy"] + b.dims["critic"]
    obs = {k: v.clone() for k, v in a.obs.items()}
    v0 = a.policy.values(obs)
    obs["critic"] = obs["critic"] + 5.0
    assert torch.equal(a.policy.values(obs), v0) and not torch.equal(b.policy.values(obs), b.policy.values(b.obs))
    env.close()
    env_b.close()


def test_a_standard_actor_critic_starts_from_a_teacher_student_checkpoint():
    """`no_teacher_student` from an FTSR checkpoint: the critics lose the z and s_t columns and
    take their mean contributions into the biases, so for any o they give what the source's
    gave with z = E[z] and s_t = E[s_t]; no actor or critic tensor is left fresh."""
    _, src = _small_learner("ftsr")
    with torch.no_grad():
        for p in src.policy.parameters():
            p.add_(0.1 * torch.randn_like(p))
        src.policy.norm["teacher"].mean.normal_()
        src.policy.norm["critic"].mean.normal_()
    _, dst = _small_learner("no_teacher_student")
    dst.load_state_dict(src.state_dict(), weights_only_policy=True)
    assert not any(k.startswith(("actor.", "critic")) for k in dst.warm_start_missing), dst.warm_start_missing
    with torch.no_grad():
        n = src.policy.norm
        z = src.policy.teacher_encoder(n["teacher"](dst.obs["teacher"])).mean(0).expand(16, -1)
        c = n["critic"](dst.obs["critic"]).mean(0).expand(16, -1)
        o = n["policy"](torch.randn(16, src.dims["policy"]))
        heads = lambda ac: [ac.critic] if ac.shared_critic else list(ac.critics)  # noqa: E731
        for a, b in zip(heads(dst.policy), heads(src.policy)):
            assert torch.allclose(a(o), b(torch.cat([z, c, o], -1)), atol=1e-4)


def test_force_0p02_is_twenty_times_the_default_beta():
    """The paper's contrast: Force0.02 is 20x its default beta (0.02 against 0.001)."""
    from ftsr_bench.recipe import resolve
    base, strong = resolve(method="ftsr").ppo.cost_beta, resolve(method="force_0p02").ppo.cost_beta
    assert all(s == pytest.approx(20 * b) for s, b in zip(strong, base))


def test_host_has_hosts_four_reward_groups_and_weights():
    """HoST's multi-critic setup: task / regularization / style / post-task critics weighted
    2.5 / 0.1 / 1 / 1 (its g1 configs), with uprightness a task term and the stand's velocity
    terms the post-task group; every Table II term in exactly one group."""
    from ftsr_bench.recipe import resolve
    from ftsr_bench.rewards import REWARD_GROUPS, TABLE_II
    ppo = resolve(method="host").ppo
    assert ppo.reward_groups == ("task", "regularization", "style", "post_task")
    assert ppo.group_weights == (2.5, 0.1, 1.0, 1.0)
    assert "orientation" in REWARD_GROUPS["task"]
    assert set(REWARD_GROUPS["post_task"]) == {"lin_vel", "ang_vel"}
    grouped = [t for g in ppo.reward_groups for t in REWARD_GROUPS[g]]
    assert sorted(t for t in grouped if t in TABLE_II) == sorted(TABLE_II)
    with pytest.raises(ValueError, match="reward_groups.*valid: task, regularization, style, post_task"):
        type(ppo)(reward_groups=("task", "posture"), group_weights=(1.0, 1.0))
