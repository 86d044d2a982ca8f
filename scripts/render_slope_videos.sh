#!/usr/bin/env bash
# The README's slope videos: a checkpoint from all four fallen poses on the hardest slope row
# (level 4 = 20 deg) in both simulators, unassisted, seed 5 (not picked), 320x240 VP8 WebM.
# usage: scripts/render_slope_videos.sh CHECKPOINT [OUT_DIR]
set -euo pipefail
ck=$1; out=${2:-videos}
mkdir -p "$out"
for pose in front back left right; do
  ftsr-bench render --checkpoint "$ck" --backend mujoco --terrain slope --level 4 --pose "$pose" \
    --seconds 5 --seed 5 --width 320 --height 240 --out "$out/slope20_${pose}_mujoco.webm"
  ftsr-bench render --checkpoint "$ck" --backend pybullet --terrain slope --level 4 --pose "$pose" \
    --seconds 8 --seed 5 --width 320 --height 240 --out "$out/slope20_${pose}_pybullet.webm"
done
