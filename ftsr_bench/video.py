"""Headless recovery videos: WebM (VP9, else VP8) that browsers play, with an overlay of
method, backend, time and base height; grids put several runs side by side."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from .atomic import replacing, write_error
from .config import TaskConfig
from backends.quiet import c_stderr_silenced
from .task import FallRecoveryTask
from backends.terrain import MAX_SLOPE_DEG, TERRAIN_TYPES, spawn_type_of

FPS = 25   # every second policy step (50 Hz)


def _writer(path: Path, width: int, height: int):
    import cv2
    for fourcc in ("VP90", "VP80"):
        with c_stderr_silenced():   # OpenCV's note on the WebM fourcc, from C
            w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), FPS, (width, height))
        if w.isOpened():
            return w
    raise RuntimeError("OpenCV cannot encode VP9 or VP8 WebM here")


def _overlay(img, lines):
    """Text lines at the top left, white on a dark outline, sized to the frame (legible from
    64 to 1,920 pixels wide)."""
    import cv2
    img = np.ascontiguousarray(img)
    scale = max(0.35, img.shape[1] / 900)
    step, thick = int(round(32 * scale)), max(1, int(round(1.5 * scale)))
    font = cv2.FONT_HERSHEY_SIMPLEX
    width = max(cv2.getTextSize(t, font, scale, thick)[0][0] for t in lines) + 16
    box = img[:step * len(lines) + step // 2, :width]
    box[:] = (box * 0.45).astype(img.dtype)   # a dark band behind the text
    for i, text in enumerate(lines):
        cv2.putText(img, text, (8, step + step * i), font, scale, (255, 255, 255), thick, cv2.LINE_AA)
    return img


def level_task(cfg: TaskConfig, level: int) -> tuple[FallRecoveryTask, int]:
    """The task of `cfg` with one env on every difficulty row of its one-type terrain, and the
    index of the env on row `level` (1 = easiest; env i spawns on row i + 1, `Terrain.spawn_points`).
    The others are simulated beside it and not shown (a few envs cost little next to rendering)."""
    levels = cfg.terrain_levels
    if not isinstance(level, int) or not 1 <= level <= levels:
        raise ValueError(f"terrain level {level!r} out of range; valid: 1..{levels}")
    if level > 1 and spawn_type_of(cfg.terrain) is None:
        raise ValueError(f"a terrain level needs a one-type terrain, not {cfg.terrain!r}; "
                         f"valid: {', '.join(TERRAIN_TYPES)}")
    task = FallRecoveryTask(dataclasses.replace(cfg, num_envs=level))
    return task, level - 1


def terrain_label(task: FallRecoveryTask, env: int) -> str:
    """`flat`, `slope 20 deg`, `steps d=0.50`: the tile type under env and its difficulty."""
    t = task.terrain
    k = int(task.tile[env])
    ttype, d = t.tile_types()[k], t.tile_levels(k) / t.levels
    if ttype == "flat":
        return "flat"
    if ttype == "slope":
        return f"slope {MAX_SLOPE_DEG * d:.0f} deg"
    return f"{ttype} d={d:.2f}"


def episode_frames(checkpoint, backend, pose, robot=None, terrain="flat", seconds=5.0, seed=0,
                   width=480, height=360, label=None, assist_scale=None, level=1):
    """Frames (RGB) of one evaluation episode (no assist) of the checkpoint's student policy,
    or of the passive robot when checkpoint is None. robot: the passive robot (default
    wheeled_biped); with a checkpoint, None or the checkpoint's own. assist_scale: replay with
    Eq. 4's force guidance at this fixed s instead (to look at what a policy does while
    assisted). level: the difficulty row of a one-type terrain the robot starts on (1 =
    easiest; slope 4 = 20 deg)."""
    ac, method, source = None, "passive (zero action)", "no policy"
    if checkpoint is not None:
        from .evaluate import eval_config, policy_from_checkpoint, with_fixed_assist
        ac, task_cfg, _, d = policy_from_checkpoint(checkpoint)
        method = d["method"]
        source = f"{Path(checkpoint).name} (it {int(d['state'].get('iteration', 0))})"
        if robot is not None and robot != task_cfg.robot:   # it was overridden without a word
            raise ValueError(f"checkpoint {str(checkpoint)!r} is a {task_cfg.robot!r} policy, not one of robot "
                             f"{robot!r}; valid: --robot {task_cfg.robot} or no --robot")
        robot = task_cfg.robot
        cfg = dataclasses.replace(
            eval_config(task_cfg, backend, terrain, 1, seed, pose=pose, standing=task_cfg.standing_reset,
                        spawn_type=spawn_type_of(terrain)),
            episode_s=max(seconds, 1.0) + 1)
        if assist_scale is not None:
            cfg = with_fixed_assist(cfg, assist_scale)
    else:
        cfg = TaskConfig(robot=robot or "wheeled_biped", backend=backend, terrain=terrain, num_envs=1, seed=seed, assist="none",
                         pose=pose, episode_s=max(seconds, 1.0) + 1)
    task, env = level_task(cfg, level)
    ground = terrain_label(task, env)
    frames = []
    try:
        obs = task.obs
        for k in range(int(round(seconds / 0.02))):
            if ac is not None:
                from .evaluate import policy_actions
                a = policy_actions(ac, obs)
            else:
                a = np.zeros((task.num_envs, task.action_dim))
            obs, *_ = task.step(a)
            if k % 2 == 0:
                img = task.backend.render(env, width, height)
                start = "standing start" if cfg.standing_reset else f"pose={pose}"
                frames.append(_overlay(img, [label or f"{method}  {source}", f"{backend}  {start}  {ground}  seed {seed}",
                                             f"t={(k + 1) * 0.02:4.2f}s  h={task.height[env]:.2f}m"]))
    finally:
        task.backend.close()
    return frames


def write_webm(frames, out) -> Path:
    out = Path(out)
    if out.suffix != ".webm":
        raise ValueError(f"video path {str(out)!r} must end in .webm")
    h, w = frames[0].shape[:2]
    with replacing(out) as tmp:
        wr = _writer(tmp, w, h)
        for f in frames:
            wr.write(np.ascontiguousarray(f[:, :, ::-1]))
        wr.release()
        # OpenCV's writer drops failed writes (a full disk) without a word: the file is read
        # back, and one that does not hold every frame fails the write and leaves the old video
        got = decoded_frames(tmp)
        if got != len(frames):
            raise write_error(out, OSError(f"the encoder wrote {got} of {len(frames)} frames"))
    return out


def decoded_frames(path) -> int:
    """How many frames a video file decodes to (0 for an empty or unreadable file)."""
    import cv2
    if not Path(path).is_file() or Path(path).stat().st_size == 0:
        return 0
    cap = cv2.VideoCapture(str(path))
    n = 0
    try:
        while cap.grab():
            n += 1
    finally:
        cap.release()
    return n


def render_episode(checkpoint, backend, pose, out, **kw) -> Path:
    return write_webm(episode_frames(checkpoint, backend, pose, **kw), out)


def render_grid(runs, out, **kw) -> Path:
    """runs: list of dicts with checkpoint, backend, pose, label -> one side-by-side WebM."""
    clips = [episode_frames(r.get("checkpoint"), r["backend"], r["pose"], label=r.get("label"), **kw) for r in runs]
    n = min(len(c) for c in clips)
    frames = [np.concatenate([c[i] for c in clips], axis=1) for i in range(n)]
    return write_webm(frames, out)
