"""Adapters for the learners this field already uses (optional extras): `rsl_rl.RslRlVecEnv`
(`pip install 'ftsr-bench[rsl_rl]'`) and `sb3.SB3VecEnv` (`pip install 'ftsr-bench[sb3]'`).
Both take `make_env`'s keyword arguments."""
