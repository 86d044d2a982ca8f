"""Per-iteration collection vs update time for the CPU and paper network presets."""
import json
import os
import sys
import time

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
import baselines
from ftsr_bench.train import build, configs_for

out = {}
for n in (256, 512, 1024):
    for net in ("cpu", "paper"):
        m = baselines.get("ftsr")
        t, p = configs_for(m, "wheeled_biped", "mujoco", "flat", n, 100, 0, network=net)
        env, learner = build(m, t, p, 0)
        learner.iterate()   # warm-up
        cs, us = [], []
        for _ in range(2):
            s = learner.iterate()
            cs.append(s["time/collection"])
            us.append(s["time/update"])
        c, u = min(cs), min(us)
        out[f"{n}_{net}"] = {"collection_s": c, "update_s": u, "update_share": u / (c + u)}
        print(n, net, f"collection {c:.2f} s, update {u:.2f} s, update share {u / (c + u):.0%}", flush=True)
        env.close()
print(json.dumps(out, indent=1))
