"""The SARAH-like biped (issue 10): model at rest (CPU MuJoCo), CPG, reward, pushes, native
physics against a plain mj_step loop, MJX sensors against mj_forward, MJX trajectories against
CPU MuJoCo (slow)."""
import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import jaxnav
from jaxnav.envs import biped
from jaxnav.sim import cpg

G = 9.81


@pytest.fixture(scope="module")
def model():
    return biped.load_model()


@pytest.fixture(scope="module")
def at_rest(model):
    d = mujoco.MjData(model)
    for _ in range(int(3.0 / model.opt.timestep)):
        mujoco.mj_step(model, d)
    mujoco.mj_forward(model, d)
    return d


def sensor(model, d, name):
    s = model.sensor(name)
    return d.sensordata[s.adr[0]:s.adr[0] + s.dim[0]]


def test_model_at_rest_forces_sum_to_weight_and_accelerometer_reads_g(model, at_rest):
    weight = model.body_subtreemass[model.body("torso").id] * G
    forces = np.array([sensor(model, at_rest, n)[0] for n in biped.FORCE_SENSORS])
    assert np.all(forces > 0.15 * weight)  # every pad carries load when standing
    assert abs(forces.sum() - weight) < 0.02 * weight
    acc = sensor(model, at_rest, "accelerometer")
    np.testing.assert_allclose(acc, [0, 0, G], atol=0.01 * G)
    np.testing.assert_allclose(sensor(model, at_rest, "gyro"), 0, atol=1e-3)
    com = at_rest.subtree_com[model.body("torso").id]
    assert 0.85 < com[2] < 0.95, com
    assert 0.85 < at_rest.qpos[2] < 1.0  # inside the alive band


def test_only_the_feet_collide(model, at_rest):
    colliding = [model.geom(i).name for i in range(model.ngeom)
                 if model.geom_contype[i] or model.geom_conaffinity[i]]
    assert sorted(colliding) == sorted(["floor", "left_front_pad", "left_back_pad", "right_front_pad",
                                        "right_back_pad"])
    assert at_rest.ncon == 4


def test_standing_is_stable_for_a_long_time(model):
    """A silent blow-up is a defect: 60 s of standing keeps the pose (at softer slide gains the
    robot slowly rolled over after 25 s)."""
    d = mujoco.MjData(model)
    for _ in range(int(60.0 / model.opt.timestep)):
        mujoco.mj_step(model, d)
    assert np.all(np.isfinite(d.qpos))
    assert abs(d.qpos[2] - 0.915) < 0.01 and np.max(np.abs(d.qpos[:2])) < 1e-3


def test_cpg_converges_critically_damped_and_exactly():
    cfg = cpg.CPGConfig()
    target = cpg.targets(cfg, jnp.array([0.0, 1.0, -1.0]))
    np.testing.assert_allclose(target, [3.0, 1.0, -0.3], rtol=1e-6)
    # "stand" mapping: the centre stands at 3 Hz, a[1] <= 0 stands, the ends reach 0 and f_max
    np.testing.assert_allclose(cpg.targets(cfg, jnp.zeros(3)), [3.0, 0.0, 0.0], atol=1e-7)
    np.testing.assert_allclose(cpg.targets(cfg, jnp.array([-1.0, -0.5, 0.5])), [0.0, 0.0, 0.15], atol=1e-7)
    np.testing.assert_allclose(cpg.targets(cfg, jnp.array([1.0, 0.5, 0.0])), [5.0, 0.5, 0.0], atol=1e-6)
    lin = cpg.CPGConfig(mapping="linear")
    np.testing.assert_allclose(cpg.targets(lin, jnp.array([0.2, 1.0, -1.0])), [3.0, 1.0, -0.3], rtol=1e-6)
    np.testing.assert_allclose(cpg.targets(lin, jnp.zeros(3)), [2.5, 0.5, 0.0], rtol=1e-6)
    with pytest.raises(ValueError, match="mapping"):
        cpg.CPGConfig(mapping="nope")
    # exact step == fine Euler integration of p'' = w^2 (p* - p) - 2 w p'
    p, v, dt = np.zeros(3), np.zeros(3), 0.05
    h = 1e-5
    for _ in range(int(dt / h)):
        acc = cfg.omega ** 2 * (np.asarray(target) - p) - 2 * cfg.omega * v
        p, v = p + h * v, v + h * acc
    st = cpg.step(cfg, cpg.init(), jnp.array([0.0, 1.0, -1.0]), dt)
    np.testing.assert_allclose(st.params, p, rtol=1e-3, atol=1e-6)
    np.testing.assert_allclose(st.rates, v, rtol=1e-3, atol=1e-5)
    # no overshoot, settled after 1 s
    for _ in range(20):
        st = cpg.step(cfg, st, jnp.array([0.0, 1.0, -1.0]), dt)
        assert st.params[0] <= 3.0 + 1e-5
    np.testing.assert_allclose(st.params, target, atol=2e-3)


def test_cpg_joint_targets():
    cfg = cpg.CPGConfig()
    stand = cpg.joint_targets(cfg, cpg.CPGState(jnp.array([3.0, 0.0, 0.0]), jnp.zeros(3), jnp.array(1.0)))
    np.testing.assert_allclose(stand, 0.0, atol=1e-7)  # A = 0: standing whatever F
    quarter = cpg.joint_targets(cfg, cpg.CPGState(jnp.array([3.0, 1.0, 0.1]), jnp.zeros(3), jnp.array(math.pi / 2)))
    # sin = 1: left hip forward, left leg lifted, right leg straight; cos = 0: no sway
    np.testing.assert_allclose(quarter, [0.0, 0.1 + cfg.hip_swing, -cfg.leg_lift, 0.0, 0.1 - cfg.hip_swing, 0.0],
                               atol=1e-6)


@pytest.mark.parametrize("t, freq, expected", [
    (1.0, 3.0, 1.0 + 1e-6),                 # T < 2: c + 1e-6
    (1.0, 2.0, 0.5 + 1e-6),
    (3.0, 3.0, 3.0 / 30),                   # 2 <= T <= 5: c T / 30
    (4.0, 4.0, 0.5 * 4.0 / 30),
    (10.0, 3.0, 10.0 / 3000),               # T > 5: c T / 3000 ...
    (10.0, 0.2, 10.0 / 3000),               # ... or T / 3000 when F < 0.5
    (10.0, 1.0, 2.0 ** -4 * 10.0 / 3000),
])
def test_study_reward_hand_computed(t, freq, expected):
    assert float(biped.study_reward(jnp.float32(t), jnp.float32(freq))) == pytest.approx(expected, rel=1e-5)


def test_push_schedule_alternates_with_configured_magnitude_duration_period():
    cfg = biped.BipedConfig(push_magnitude=20.0, push_duration=0.2, push_period=5.0, push_randomization=0.25)
    t = np.arange(0, 40, 0.05)
    f = np.asarray(jax.vmap(lambda tt: biped.push_force(tt, jnp.uint32(7), 1.0, 3.0, cfg))(jnp.asarray(t)))
    on = np.abs(f) > 0
    starts = t[1:][on[1:] & ~on[:-1]]
    np.testing.assert_allclose(starts, 3.0 + 5.0 * np.arange(len(starts)), atol=1e-4)
    assert len(starts) == 8
    assert np.sum(on) == 8 * 4  # 0.2 s = 4 steps of 50 ms
    signs = [np.sign(f[(t >= s - 1e-6)][0]) for s in starts]
    assert signs == [1, -1] * 4
    mags = np.abs(f[on])
    assert np.all((mags >= 15.0 - 1e-4) & (mags <= 25.0 + 1e-4)) and np.ptp(mags) > 0.5


def test_config_errors():
    with pytest.raises(ValueError, match="physics"):
        jaxnav.make("biped", physics="gpu")
    with pytest.raises(ValueError, match="control_dt"):
        jaxnav.make("biped", control_dt=0.012)
    with pytest.raises(ValueError, match="push_randomization"):
        jaxnav.make("biped", push_randomization=2.0)
    with pytest.raises(ValueError, match="native_exact"):
        jaxnav.make("biped", native_exact=1)


@pytest.fixture(scope="module")
def native_env():
    return jaxnav.make("biped", physics="native", push_magnitude=20.0)


@pytest.fixture(scope="module")
def native_rollout(native_env):
    """40 steps of 3 envs under a fixed CPG (3 Hz, amplitude 0.2, lean 0.05 rad) with pushes."""
    env = native_env
    n, steps = 3, 100
    action = jnp.tile(jnp.array([0.0, 0.2, 1.0 / 6.0]), (n, 1))

    @jax.jit
    def run(key):
        s0 = jax.vmap(env.reset)(jax.random.split(key, n))

        def body(s, _):
            ns = jax.vmap(env.step)(s, action)
            return ns, (ns.pipeline_state.qpos, ns.pipeline_state.qvel, ns.pipeline_state.ctrl,
                        ns.pipeline_state.sensordata, ns.obs, ns.reward, ns.done)
        return s0, jax.lax.scan(body, s0, None, length=steps)

    s0, (last, traj) = run(jax.random.PRNGKey(3))
    return env, s0, jax.device_get(traj)


def test_env_spaces_and_outcomes(native_env, native_rollout):
    env, s0, (qpos, qvel, ctrl, sens, obs, rew, done) = native_rollout
    assert env.observation_space.shape == (16,) and env.action_space.shape == (3,)
    assert env.outcomes.names == ("fell", "survived") and env.episode_length == 3000
    assert obs.shape == (100, 3, 16)
    np.testing.assert_allclose(np.asarray(s0.obs[0, :3]), [0, 0, G], atol=0.05)
    assert np.all(done == 0) and np.all(rew > 0)  # a gentle gait under 20 N pushes stands
    assert np.any(ctrl[:, :, 6] != 0)  # pushes happened (first at 3-4.25 s)
    np.testing.assert_allclose(obs[:, :, 6:10], sens[:, :, 6:10] / 10.0, rtol=1e-6)
    np.testing.assert_allclose(obs[:, :, 14:16] - qpos[:, :, [9, 12]], 0.895, atol=1e-6)


def test_native_physics_equals_a_plain_mj_step_loop(native_env, native_rollout):
    """Native physics is one float64 CPU MuJoCo run: replaying the same controls with mj_step from
    the env's exact start state (cold solver start per control step) gives the same states, bit for
    bit after rounding to the float32 the JAX side reads."""
    env, s0, (qpos, qvel, ctrl, sens, *_rest) = native_rollout
    m = env.mj_model
    d = mujoco.MjData(m)
    e = 1
    start = np.ascontiguousarray(np.asarray(s0.pipeline_state.userdata[e]), np.uint32).view(np.float64)
    mujoco.mj_setState(m, d, start, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    np.testing.assert_array_equal(d.qpos.astype(np.float32), np.asarray(s0.pipeline_state.qpos[e]))
    for k in range(20):
        d.ctrl[:] = ctrl[k, e]
        d.qacc_warmstart[:] = 0  # the stepper starts every control step's solve cold
        for _ in range(env.config.substeps):
            mujoco.mj_step(m, d)
        np.testing.assert_array_equal(d.qpos.astype(np.float32), qpos[k, e])
        np.testing.assert_array_equal(d.qvel.astype(np.float32), qvel[k, e])
        np.testing.assert_array_equal(d.sensordata.astype(np.float32), sens[k, e])


def test_mjx_sensors_equal_mj_forward_on_rollout_states(native_rollout):
    """On states reached by a rollout, mjx.forward's IMU and foot forces equal mj_forward's.
    Tolerances: foot forces 0.05 N (of ~45 N per pad), accelerometer 1e-2 m/s^2, gyro 1e-4 rad/s."""
    from mujoco import mjx
    env, _, (qpos, qvel, ctrl, *_rest) = native_rollout
    m = env.mj_model
    picks = [(k, e) for k in (5, 40, 62, 99) for e in range(3)]
    q = jnp.asarray(np.stack([qpos[k, e] for k, e in picks]))
    v = jnp.asarray(np.stack([qvel[k, e] for k, e in picks]))
    u = jnp.asarray(np.stack([ctrl[k, e] for k, e in picks]))
    mx = mjx.put_model(m)
    d0 = mjx.make_data(mx)
    fwd = jax.jit(jax.vmap(lambda q, v, u: mjx.forward(mx, d0.replace(qpos=q, qvel=v, ctrl=u)).sensordata))
    got = np.asarray(fwd(q, v, u))
    d = mujoco.MjData(m)
    for i, (k, e) in enumerate(picks):
        d.qpos[:], d.qvel[:], d.ctrl[:] = np.asarray(q[i]), np.asarray(v[i]), np.asarray(u[i])
        d.qacc_warmstart[:] = 0
        mujoco.mj_forward(m, d)
        for name, tol in (("LF", 0.05), ("LB", 0.05), ("RF", 0.05), ("RB", 0.05),
                          ("accelerometer", 1e-2), ("gyro", 1e-4)):
            s = m.sensor(name)
            sl = slice(s.adr[0], s.adr[0] + s.dim[0])
            np.testing.assert_allclose(got[i, sl], d.sensordata[sl], atol=tol, err_msg=f"{name} at {k, e}")


@pytest.mark.slow
def test_mjx_trajectory_follows_cpu_mujoco():
    """MJX physics follows CPU MuJoCo for 2 s (40 control steps, 400 physics steps) under a fixed
    CPG with pushes: qpos within 1e-3 and the central body height within 1e-4 m."""
    env = jaxnav.make("biped", push_magnitude=20.0, push_start=0.5, push_randomization=0.0)
    envn = jaxnav.make("biped", physics="native", push_magnitude=20.0, push_start=0.5, push_randomization=0.0)
    action = jnp.tile(jnp.array([0.0, 0.2, 1.0 / 6.0]), (2, 1))

    def run(e):
        @jax.jit
        def go(key):
            s = jax.vmap(e.reset)(jax.random.split(key, 2))
            return jax.lax.scan(lambda s, _: (lambda ns: (ns, ns.pipeline_state.qpos))(jax.vmap(e.step)(s, action)),
                                s, None, length=40)[1]
        return np.asarray(go(jax.random.PRNGKey(0)))

    q_mjx, q_cpu = run(env), run(envn)
    np.testing.assert_allclose(q_mjx, q_cpu, atol=1e-3)
    np.testing.assert_allclose(q_mjx[..., 2], q_cpu[..., 2], atol=1e-4)


def test_dynamic_turtlebot_with_mjx_at_4096_envs_is_refused_up_front():
    from jaxnav.envs import wrap_for_training
    env = jaxnav.make("corridor", mode="dynamic")
    with pytest.raises(ValueError, match="physics='native'"):
        wrap_for_training(env, num_envs=4096)
    wrap_for_training(jaxnav.make("corridor", mode="dynamic", physics="native"), num_envs=4096)  # accepted


def test_experiment_smoke(tmp_path):
    """python -m experiments.biped end to end at a tiny scale: two training segments (a checkpoint
    and an exact resume between them), the study's test after each, summary.json and figures."""
    import json

    from experiments import biped as exp
    out = tmp_path / "run"
    res = exp.main(["--model", "study", "--num-envs", "4", "--steps", "400", "--chunk-steps", "50", "--evals", "2",
                    "--test-episodes", "2", "--test-steps", "40", "--out", str(out), "--no-progress",
                    "--no-filmstrip", "--no-until-solved"])
    summary = json.loads((out / "summary.json").read_text())
    ev = summary["eval"]
    assert ev["episodes"] == 2 and len(ev["rewards"]) == 2 and len(ev["steps"]) == 2
    assert 0 <= ev["survived"] <= 2 and all(1 <= s <= 40 for s in ev["steps"])
    assert ev["mean_reward"] == pytest.approx(np.mean(ev["rewards"]), abs=0.01)
    assert len(summary["evals"]) == 2 and summary["env_steps"] == 400
    assert "time_to_solve" in summary
    for name in ("metrics.csv", "checkpoint.npz", "reward_curve.png", "test_table.png", "episode.png"):
        assert (out / name).exists(), name
    assert res[0]["eval"]["survived"] == ev["survived"]
