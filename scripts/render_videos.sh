#!/usr/bin/env bash
# The README's videos: a checkpoint from all four fallen poses in both simulators, unassisted,
# seed 5 (not picked), 320x240 VP8 WebM. usage: scripts/render_videos.sh CHECKPOINT [OUT_DIR]
set -euo pipefail
ck=$1; out=${2:-videos}
mkdir -p "$out"
for pose in front back left right; do
  ftsr-bench render --checkpoint "$ck" --backend mujoco --pose "$pose" --seconds 4 --seed 5 \
    --width 320 --height 240 --out "$out/ftsr_${pose}_mujoco.webm"
  ftsr-bench render --checkpoint "$ck" --backend pybullet --pose "$pose" --seconds 8 --seed 5 \
    --width 320 --height 240 --out "$out/ftsr_${pose}_pybullet.webm"
done
