import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import torch  # noqa: E402

torch.set_num_threads(1)


@pytest.fixture
def biped():
    import robots
    return robots.get("wheeled_biped")


def lying_pose(spec, n, pitch=-np.pi / 2, z=None):
    from ftsr_bench.rotations import quat_from_euler
    quat = quat_from_euler(np.zeros(n), np.full(n, pitch), np.zeros(n))
    pos = np.zeros((n, 3))
    pos[:, 2] = spec.lying_height_max + 0.05 if z is None else z
    return pos, quat, np.tile(spec.arr("default_joint_pos"), (n, 1))
