"""MuJoCo vs PyBullet: the same spec, PD law and forces give the same physics. Tolerances and
their reasons are stated by each check (ftsr_bench/consistency.py)."""
import numpy as np
import pytest

import backends
from ftsr_bench.consistency import format_report, run_checks


@pytest.fixture(scope="module")
def report():
    return run_checks("wheeled_biped")


def test_all_checks_pass(report):
    failed = [c["name"] for c in report["checks"] if not c["passed"]]
    assert not failed, format_report(report)
    names = " ".join(c["name"] for c in report["checks"])
    for key in ("masses", "inertias", "limits", "free fall", "settle", "PD step", "hover", "wheels",
                "contact force"):
        assert key in names


def test_report_states_gaps_and_reasons(report):
    for c in report["checks"]:
        assert c["why"] and c["tolerance"] >= 0 and np.isfinite(c["gap"])
    text = format_report(report)
    assert "all passed" in text


def test_pybullet_backend_protocol(biped):
    be = backends.make("pybullet", biped, "mixed", 3, num_workers=2)
    try:
        pos, _ = be.terrain.spawn_points(3)
        quat = np.tile([1.0, 0, 0, 0], (3, 1))
        be.reset(np.arange(3), pos + [0, 0, 0.3], quat, np.tile(biped.default_joint_pos, (3, 1)))
        be.randomize([1], {"friction": np.array([0.5]), "base_mass_offset": np.array([1.0])})
        for _ in range(50):
            be.step(np.tile(biped.default_joint_pos, (3, 1)), np.zeros((3, 2)))
        st = be.state()
        assert st.base_pos.shape == (3, 3) and st.base_quat.shape == (3, 4)
        assert np.allclose(np.linalg.norm(st.base_quat, axis=1), 1.0)
        # resting on the terrain: on its own tile, near the ground height there
        ground = be.terrain.height_at(st.base_pos[:, 0], st.base_pos[:, 1])
        assert np.all(st.base_pos[:, 2] - ground < 0.5) and np.all(st.base_pos[:, 2] - ground > 0.0)
        img = be.render(2, 96, 72)
        assert img.shape == (72, 96, 3) and img.std() > 5
    finally:
        be.close()


def test_pybullet_bad_urdf(biped, tmp_path):
    import dataclasses
    bad = tmp_path / "broken.urdf"
    bad.write_text("<robot name='x'><link name='base_link'>")
    spec = dataclasses.replace(biped, urdf_path=str(bad))
    with pytest.raises(ValueError, match="could not load"):
        backends.make("pybullet", spec, "flat", 1, num_workers=1)
