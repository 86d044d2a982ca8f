"""Statistics across seeds for `compare`: the field's robust aggregate (Agarwal et al., "Deep
Reinforcement Learning at the Edge of the Statistical Precipice", NeurIPS 2021; the rliable
package): the interquartile mean and its stratified-bootstrap confidence interval.

    IQM(x) = mean of the middle 50 % of the sorted scores: floor(n / 4) dropped at each end
             (scipy.stats.trim_mean(x, 0.25), as rliable computes it)
    CI     = percentiles (alpha / 2, 1 - alpha / 2) of IQM over `reps` resamples, each drawing
             every task's runs with replacement within that task (stratified), so a task with
             more runs does not weigh more

With n <= 3 runs of one task nothing is trimmed and the IQM is the mean; the interval then shows
how far three seeds are from settling anything.
"""
from __future__ import annotations

import numpy as np


def iqm(scores) -> float:
    x = np.sort(np.asarray(scores, dtype=np.float64).ravel())
    if x.size == 0:
        raise ValueError("iqm of no scores; valid: one or more")
    cut = int(np.floor(0.25 * x.size))
    return float(x[cut:x.size - cut].mean())


def stratified_bootstrap_ci(tasks, statistic=iqm, reps: int = 2000, alpha: float = 0.05,
                            seed: int = 0) -> tuple[float, float]:
    """(low, high) of `statistic` over the runs of every task in `tasks` (a list of score
    arrays, one per task), each resample drawing each task's runs with replacement."""
    tasks = [np.asarray(t, dtype=np.float64).ravel() for t in tasks]
    if not tasks or any(t.size == 0 for t in tasks):
        raise ValueError("a bootstrap needs one or more runs in every task")
    rng = np.random.default_rng(seed)
    stats = np.empty(reps)
    for i in range(reps):
        stats[i] = statistic(np.concatenate([t[rng.integers(0, t.size, t.size)] for t in tasks]))
    return float(np.percentile(stats, 100 * alpha / 2)), float(np.percentile(stats, 100 * (1 - alpha / 2)))


def summary(tasks) -> dict:
    """Per-seed values, mean, std (only with >= 2 runs: one run has no spread), IQM and its
    95 % stratified-bootstrap interval, over the runs of `tasks` (a list of score lists)."""
    runs = [float(v) for t in tasks for v in t]
    return {"runs": len(runs), "mean": float(np.mean(runs)),
            "std": float(np.std(runs, ddof=1)) if len(runs) >= 2 else None,
            "iqm": iqm(runs), "iqm_ci95": list(stratified_bootstrap_ci(tasks))}
