"""`ftsr-bench demo` (= `make demo`): the main job on the embedded default (MuJoCo, wheeled
biped). Evaluates the best shipped checkpoint (flat ground and slopes, both simulators) on both
backends, renders a recovery video and a frame strip of it, plots the success per pose, runs the
simulator benchmark, writes a short report and prints where everything is. Without a shipped
checkpoint it runs a short real training instead and says so."""
from __future__ import annotations

import time
from pathlib import Path

from .atomic import write_json, write_text

CHECKPOINTS = Path(__file__).resolve().parent.parent / "checkpoints"
SHIPPED = CHECKPOINTS / "ftsr_one_command_slope_s12.pt"   # the best on flat, slopes and PyBullet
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
    strip = frame_strip(video, out / "recovery_strip.png")
    plot = plot_per_pose(results, out / "success_per_pose.png")
    print("benchmarking the simulator ...")
    bench = bench_sim("mujoco", "wheeled_biped", 64 if quick else 256, 50 if quick else 150)
    lines += ["", "## Simulator throughput (this machine)", "", "```", format_table(bench), "```", "",
              f"Video: `{video}`", "", f"![the recovery, frame by frame]({strip.name})", "",
              f"![success per fallen pose]({plot.name})", "",
              f"Checkpoint: `{ckpt}`", "", f"Demo wall time: {time.time() - t0:.0f} s"]
    report = out / "report.md"
    write_text(report, "\n".join(lines) + "\n")
    write_json(out / "results.json", {"eval": results, "warm_start": warm, "bench": bench})
    print("\n".join(lines))
    print(f"\nreport: {report}\nvideo: {video}\nresults: {out / 'results.json'}")
    return 0


def frame_strip(video: Path, out: Path, frames: int = 6, width: int = 200) -> Path:
    """`frames` evenly spaced frames of a video side by side, each `width` pixels wide, as PNG."""
    import cv2
    import numpy as np

    from .atomic import replacing
    cap = cv2.VideoCapture(str(video))
    images = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        images.append(f)
    cap.release()
    pick = [images[i] for i in np.linspace(0, len(images) - 1, frames).astype(int)]
    h = int(round(width * pick[0].shape[0] / pick[0].shape[1]))
    with replacing(out) as tmp:
        if not cv2.imwrite(str(tmp), np.concatenate([cv2.resize(f, (width, h)) for f in pick], 1)):
            raise OSError(f"could not write {out}")
    return out


def plot_per_pose(results: dict, out: Path) -> Path:
    """Bars of the success per fallen pose, one group per backend."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from .atomic import replacing
    poses = list(next(iter(results.values()))["per_pose_success"])
    fig, ax = plt.subplots(figsize=(6, 3))
    x = np.arange(len(poses))
    for k, (backend, r) in enumerate(results.items()):
        ax.bar(x + 0.4 * k - 0.2, [r["per_pose_success"][p] for p in poses], 0.4, label=backend)
    ax.set_xticks(x, poses)
    ax.set_ylabel("success (%)")
    ax.set_ylim(0, 105)
    ax.set_title("unassisted recovery, flat ground, by fallen pose")
    ax.legend(fontsize=8)
    fig.tight_layout()
    with replacing(out) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return out
