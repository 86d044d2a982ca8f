#!/usr/bin/env bash
# The compared methods at the same budget from the same start (issue 7): each continues the same
# assisted FTSR checkpoint for ITERS iterations with the task flags of the final FTSR phase
# (runs/ftsr_adapt8), then is evaluated without assistance (200 episodes, flat, MuJoCo).
# usage: scripts/ablation_from_start.sh START_CHECKPOINT ITERS OUT_ROOT METHOD...
# EXTRA="--seed 1 --set task.friction_combine=robot" adds train flags (the first seed's runs: seed 0,
# robot rule, the default before the paper's friction rule existed).
set -euo pipefail
start=$1; iters=$2; root=$3; shift 3
for m in "$@"; do
  ftsr-bench train --method "$m" --terrain mixed --num-envs 512 --iterations "$iters" \
    --set task.force.schedule=adaptive --set task.force.adapt_start=0.1 \
    --set task.force.adapt_statistic=episode_success --set task.force.adapt_low=0.5 --set task.force.adapt_high=0.7 \
    --set task.initial_stage=1 --set task.episode_s=6 --set task.pose_curriculum=true --set task.assist_dropout=0.3 \
    --init-from "$start" --out "$root/$m" --set run.checkpoint_every=25 --set run.keep_every=50 --no-progress ${EXTRA:-}
  ftsr-bench eval --checkpoint "$root/$m/checkpoint_last.pt" --terrain flat --episodes 200 --seed 777 \
    --json "$root/$m/eval_flat_mujoco.json" > /dev/null
done
