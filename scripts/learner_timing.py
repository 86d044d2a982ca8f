"""Per-iteration collection vs update time for the CPU and paper network presets (and the CPU
preset with a bfloat16 update, eager and torch.compile'd): python scripts/learner_timing.py [--quick]"""
import json
import os
import sys

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
import baselines
from ftsr_bench.train import build, configs_for

quick = "--quick" in sys.argv
cases = [(n, net, prec, "flat", False) for n in (256, 512, 1024) for net, prec in
         (("cpu", "float32"), ("cpu", "bfloat16"), ("paper", "float32"))]
cases += [(512, "cpu", "float32", "flat", True), (512, "cpu", "bfloat16", "flat", True)]
cases += [(512, "cpu", "float32", "mixed", False), (512, "cpu", "bfloat16", "mixed", False),
          (512, "cpu", "bfloat16", "mixed", True)]
if quick:
    cases = [c for c in cases if c[0] == 512]
out = {}
for n, net, prec, terrain, comp in cases:
    m = baselines.get("ftsr")
    t, p = configs_for(m, "wheeled_biped", "mujoco", terrain, n, 100, 0,
                       {"ppo.network": net, "ppo.shared_critic": net == "cpu", "ppo.update_precision": prec,
                        "ppo.compile_update": comp})
    env, learner = build(m, t, p, 0)
    first = learner.iterate()["time/update"]   # warm-up (the robots fall and settle; compilation)
    learner.iterate()
    cs, us = [], []
    for _ in range(3):
        s = learner.iterate()
        cs.append(s["time/collection"])
        us.append(s["time/update"])
    c, u = min(cs), min(us)
    key = f"{n}_{net}_{prec}_{terrain}" + ("_compiled" if comp else "")
    out[key] = {"collection_s": c, "update_s": u, "update_share": u / (c + u), "first_update_s": first}
    print(key, f"collection {c:.2f} s, update {u:.2f} s, update share {u / (c + u):.0%}, "
               f"first update {first:.1f} s", flush=True)
    env.close()
print(json.dumps(out, indent=1))
