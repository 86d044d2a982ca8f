#!/usr/bin/env bash
# Evaluate checkpoints the way issue 7 asks: no assist, 200 episodes, all four poses, fresh seed.
# usage: scripts/final_eval.sh OUT_DIR CHECKPOINT...
set -euo pipefail
out=$1; shift
mkdir -p "$out"
for ck in "$@"; do
  name=$(basename "$ck" .pt)
  for spec in "mujoco flat" "mujoco slope" "pybullet flat"; do
    set -- $spec
    ftsr-bench eval --checkpoint "$ck" --backend "$1" --terrain "$2" --episodes 200 --seed 777 \
      --json "$out/${name}_$1_$2.json" > /dev/null
    python -c "import json,sys; r=json.load(open(sys.argv[1])); print(sys.argv[2], sys.argv[3], sys.argv[4], f\"{r['success_rate']:.1f} %\", r.get('per_pose_success'))" \
      "$out/${name}_$1_$2.json" "$name" "$1" "$2"
  done
done
