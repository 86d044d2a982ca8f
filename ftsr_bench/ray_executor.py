"""Run `compare` cells on an existing Ray cluster (`pip install ftsr-bench[ray]`).

Each cell is one Ray task (1 CPU) executing the same `run_cell` as the local process pool;
results are written into the shared output folder by the task, so the cluster nodes must see
the same filesystem path (as on a shared-disk cluster or a single machine)."""
from __future__ import annotations


def run_cells_on_ray(cells, address=None):
    try:
        import ray
    except ImportError:
        raise RuntimeError("the Ray executor needs Ray: pip install 'ftsr-bench[ray]'") from None
    from .compare import run_cell
    if not ray.is_initialized():
        ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)
    remote = ray.remote(num_cpus=1)(run_cell)
    futures = [remote.remote(c) for c in cells]
    results = []
    for c, f in zip(cells, futures):
        r = ray.get(f)
        print(f"  done (ray): {c['dir']}: " + ", ".join(f"{b} {e['success_rate']:.1f}%" for b, e in r["eval"].items()))
        results.append(r)
    return results
