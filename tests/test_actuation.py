import mujoco
import numpy as np

from backends.actuation import actuate, motor_limit, pd_torque


def test_pd_law_values():
    q_t, v_t = np.array([[0.5, 0.0]]), np.array([[0.0, 3.0]])
    q, qd = np.array([[0.2, 1.0]]), np.array([[1.0, 2.0]])
    tau = pd_torque(q_t, v_t, q, qd, np.array([100.0, 0.0]), np.array([2.0, 1.5]), np.array([False, True]))
    assert np.allclose(tau, [[100 * 0.3 - 2.0, 1.5 * 1.0]])


def test_motor_torque_speed_line():
    effort, vmax = np.array([120.0]), np.array([15.0])
    for qd in (0.0, 3.75, 7.5, 15.0, 20.0):
        limit = 120.0 * max(0.0, 1 - qd / 15.0)
        assert np.isclose(motor_limit(np.array([[500.0]]), np.array([[qd]]), effort, vmax)[0, 0], limit)
        # motoring the other way is symmetric
        assert np.isclose(motor_limit(np.array([[-500.0]]), np.array([[-qd]]), effort, vmax)[0, 0], -limit)
        # braking (torque against velocity) keeps the full effort limit
        assert np.isclose(motor_limit(np.array([[-500.0]]), np.array([[qd]]), effort, vmax)[0, 0], -120.0)
    # inside the line nothing is clipped
    assert np.isclose(motor_limit(np.array([[30.0]]), np.array([[7.5]]), effort, vmax)[0, 0], 30.0)


def test_velocity_limit_scale_moves_each_envs_torque_speed_line():
    """`velocity_limit_scale` multiplies the no-load speed of the chosen envs' motors only: at
    7.5 rad/s a 15 rad/s leg motor has half its 120 N m left, one scaled x3 (45 rad/s) 5/6."""
    import robots
    from backends.base import Actuators, check_params
    spec = robots.get("wheeled_biped")
    act = Actuators(spec, 3)
    act.randomize(np.array([1]), {"velocity_limit_scale": np.array([3.0])})
    assert np.allclose(act.vmax[[0, 2]], spec.arr("velocity_limit"))
    assert np.allclose(act.vmax[1], 3.0 * spec.arr("velocity_limit"))
    leg = spec.arr("velocity_limit") == 15.0
    qd = np.where(leg, 7.5, 0.0) * np.ones((3, 1))
    tau = motor_limit(np.full((3, spec.num_joints), 500.0), qd, spec.arr("effort_limit"), act.vmax)
    assert np.allclose(tau[0, leg], 60.0) and np.allclose(tau[2, leg], 60.0)
    assert np.allclose(tau[1, leg], 100.0)
    check_params({"velocity_limit_scale": np.ones(2)}, 2)   # a known parameter, one per env


def test_pd_single_joint_matches_analytic():
    """A fixed-base hinge driven by the shared actuation function at 200 Hz follows the
    damped-oscillator solution of I qdd = kp (q* - q) - kd qd."""
    I, kp, kd, q_star = 0.05, 20.0, 1.2, 0.3
    xml = f"""<mujoco><option timestep="0.005" gravity="0 0 0" integrator="implicitfast"/>
      <worldbody><body><joint name="j" type="hinge" axis="0 0 1"/>
      <geom type="box" size="0.1 0.1 0.1" mass="1e-9" contype="0" conaffinity="0"/>
      <inertial pos="0 0 0" mass="1" diaginertia="{I} {I} {I}"/></body></worldbody>
      <actuator><motor joint="j" gear="1"/></actuator></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    ts, qs = [], []
    for k in range(400):
        tau = actuate(np.array([[q_star]]), np.zeros((1, 1)), d.qpos[None, :1], d.qvel[None, :1],
                      np.array([kp]), np.array([kd]), np.array([False]), np.array([1e3]), np.array([1e3]))
        d.ctrl[0] = tau[0, 0]
        mujoco.mj_step(m, d)
        ts.append(d.time)
        qs.append(d.qpos[0])
    t = np.array(ts)
    wn = np.sqrt(kp / I)
    zeta = kd / (2 * np.sqrt(kp * I))
    wd = wn * np.sqrt(1 - zeta ** 2)
    analytic = q_star * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta ** 2) * np.sin(wd * t)))
    assert np.max(np.abs(np.array(qs) - analytic)) < 0.02 * q_star * 2
    assert abs(qs[-1] - q_star) < 1e-3
