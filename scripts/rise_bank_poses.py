"""Which fallen poses a run's rise bank holds, at each of its kept checkpoints (diagnostic for
`task.rise_starts`: does a pose the policy fails from still get rise starts?):
python scripts/rise_bank_poses.py RUN_FOLDER ITERATION [ITERATION ...]"""
import sys
from pathlib import Path

import numpy as np

from ftsr_bench.checkpoint import load
from ftsr_bench.config import POSES

if len(sys.argv) < 3:
    raise SystemExit(__doc__)
run = Path(sys.argv[1])
print(f"{run}: share of the bank's states by the pose their rise started from")
print("iteration | states | rises committed | " + " | ".join(POSES))
for it in sys.argv[2:]:
    bank = load(run / f"checkpoint_{int(it):05d}.pt")[0].get("extra", {}).get("env_state", {}).get("rise_bank")
    if bank is None:
        raise SystemExit(f"{run}/checkpoint_{int(it):05d}.pt holds no rise bank (trained without task.rise_starts)")
    filled, _, rises = (int(v) for v in bank["counters"])
    share = np.bincount(bank["bank_pose"].numpy()[:filled], minlength=len(POSES)) / max(filled, 1)
    print(f"{int(it):9d} | {filled:6d} | {rises:15d} | " + " | ".join(f"{v:.2f}" for v in share))
