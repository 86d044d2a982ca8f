"""`ftsr-bench demo` (= `make demo`): the main job on the embedded default (MuJoCo, wheeled
biped). Evaluates the shipped checkpoint on both backends, renders a recovery video, runs the
simulator benchmark, writes a short report and prints where everything is. Without a shipped
checkpoint it runs a short real training instead and says so."""
from __future__ import annotations

import time
from pathlib import Path

from .atomic import write_json, write_text

CHECKPOINTS = Path(__file__).resolve().parent.parent / "checkpoints"
SHIPPED = CHECKPOINTS / "ftsr_wheeled_biped.pt"
WARM_START = CHECKPOINTS / "walk_pretrain_wheeled_biped.pt"


def demo(out: Path, quick: bool = False) -> int:
    from .bench import bench_sim, format_table
    from .evaluate import evaluate_checkpoint
    from .video import render_episode
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    lines = ["# ftsr-bench demo report", ""]
    ckpt = SHIPPED
    if not ckpt.exists():
        import baselines
        from .train import configs_for, train
        print("no shipped checkpoint found: running a short real training instead (ftsr, 20 iterations)")
        m = baselines.get("ftsr")
        iters = 5 if quick else 20
        task_cfg, ppo_cfg = configs_for(m, "wheeled_biped", "mujoco", "flat", 128, iters, 0)
        train(m, task_cfg, ppo_cfg, iters, out / "train", progress=False)
        ckpt = out / "train" / "checkpoint_last.pt"
        lines += [f"No shipped checkpoint: trained `ftsr` for {iters} iterations here (a policy this short "
                  "does not stand up yet; it shows the pipeline).", ""]
    episodes = 16 if quick else 100
    results, warm = {}, {}
    if WARM_START.exists():
        print(f"evaluating the shipped walking warm start {WARM_START.name} (standing starts, 0.8 m/s command) ...")
        lines += ["## Shipped walking warm start (balance from standing, commanded 0.8 m/s, 10 s)", "",
                  "| backend | success % | episodes |", "|---|---|---|"]
        for backend in ("mujoco", "pybullet"):
            r = evaluate_checkpoint(WARM_START, backend, "flat", episodes, seed=2026, num_envs=min(episodes, 100),
                                    standing=True, command=0.8)
            warm[backend] = r
            lines.append(f"| {backend} | {r['success_rate']:.1f} | {r['episodes']} |")
        lines.append("")
    for backend in ("mujoco", "pybullet"):
        print(f"evaluating {ckpt.name} on {backend} ({episodes} episodes, no assist, all four poses) ...")
        results[backend] = evaluate_checkpoint(ckpt, backend, "flat", episodes, seed=2026,
                                               num_envs=min(episodes, 100))
    lines += ["## Evaluation (flat ground, no assist force, 10 s episodes, all four poses)", "",
              "| backend | success % | E_feet | E_smth | E_engy | episodes |", "|---|---|---|---|---|---|"]
    fmt = lambda v: "/" if v is None else f"{v:.2f}"  # noqa: E731
    for b, r in results.items():
        lines.append(f"| {b} | {r['success_rate']:.1f} | {fmt(r['e_feet'])} | {fmt(r['e_smth'])} | "
                     f"{fmt(r['e_engy'])} | {r['episodes']} |")
    print("rendering a recovery video ...")
    video = render_episode(ckpt, "mujoco", "back", out / "recovery_back_mujoco.webm", seconds=4.0 if quick else 6.0)
    print("benchmarking the simulator ...")
    bench = bench_sim("mujoco", "wheeled_biped", 64 if quick else 256, 50 if quick else 150)
    lines += ["", "## Simulator throughput (this machine)", "", "```", format_table(bench), "```", "",
              f"Video: `{video}`", "", f"Checkpoint: `{ckpt}`", "", f"Demo wall time: {time.time() - t0:.0f} s"]
    report = out / "report.md"
    write_text(report, "\n".join(lines) + "\n")
    write_json(out / "results.json", {"eval": results, "warm_start": warm, "bench": bench})
    print("\n".join(lines))
    print(f"\nreport: {report}\nvideo: {video}\nresults: {out / 'results.json'}")
    return 0
