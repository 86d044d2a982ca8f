#!/usr/bin/env bash
# Evaluate checkpoints the way issue 7 asks: no assist, 200 episodes, all four poses, fresh seed;
# DR friction and restitution by the paper's rule (average), plus MuJoCo flat with the harsher
# robot-only friction rule.
# usage: scripts/final_eval.sh OUT_DIR CHECKPOINT...
set -euo pipefail
out=$1; shift
mkdir -p "$out"
for ck in "$@"; do
  name=$(basename "$ck" .pt)
  for spec in "mujoco flat average" "mujoco slope average" "pybullet flat average" "mujoco flat robot"; do
    set -- $spec
    f="$out/${name}_$1_$2_$3.json"
    ftsr-bench eval --checkpoint "$ck" --backend "$1" --terrain "$2" --friction-combine "$3" \
      --episodes 200 --seed 777 --json "$f" > /dev/null
    python -c "import json,sys; r=json.load(open(sys.argv[1])); print(sys.argv[2], *sys.argv[3:], f\"{r['success_rate']:.1f} %\", r.get('per_pose_success'), r.get('per_level_success', ''), 'E_feet', r['e_feet'], 'E_smth', r['e_smth'], 'E_engy', r['e_engy'])" \
      "$f" "$name" "$1" "$2" "$3"
  done
done
