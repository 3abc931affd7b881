"""jaxnav.export + jaxnav.policy: the NumPy policy equals the JAX one on 10,000 recorded observations,
for every navigation agent (DDPG / TD3 actors, DQN / QR-DQN Q-networks), and imports no JAX."""
import dataclasses
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav
from jaxnav import agents, export
from jaxnav import policy as policy_lib
from jaxnav.envs import base as env_base
from jaxnav.envs import wrap_for_training

N_ENVS, N_STEPS = 100, 100   # 10,000 observations


def recorded_observations(env, key):
    """10,000 observations of N_ENVS robots driven by random actions (resets included)."""
    benv = wrap_for_training(env, N_ENVS, 200)
    space = env_base.action_space(env)

    def step(state, k):
        if hasattr(space, "n"):
            a = jax.random.randint(k, (N_ENVS,), 0, space.n)
        else:
            a = jax.random.uniform(k, (N_ENVS, 2), minval=-1.0, maxval=1.0)
        state = benv.step(state, a)
        return state, state.obs

    state = benv.reset(key)
    _, obs = jax.jit(lambda s: jax.lax.scan(step, s, jax.random.split(key, N_STEPS)))(state)
    return np.asarray(obs).reshape(-1, obs.shape[-1])


@pytest.fixture(scope="module")
def corridor():
    return jaxnav.make("corridor")


@pytest.fixture(scope="module")
def corridor_obs(corridor):
    return recorded_observations(corridor, jax.random.PRNGKey(1))


def _agent(algo, preset, env, obs, **over):
    acfg = agents.make_config(algo, preset, **over)
    mod = agents.get(algo)
    st = mod.init(acfg, jax.random.PRNGKey(3), env_base.observation_space(env), env_base.action_space(env), 4)
    if getattr(acfg, "normalize_obs", False):
        st = mod.observe(acfg, st, jnp.asarray(obs[:5000]))
    return mod, acfg, st


@pytest.mark.parametrize("algo, preset, over", [
    ("ddpg", "parallel", {"angle_inputs": (25,), "normalize_obs": True}),
    ("td3", "parallel", {"layer_norm": True}),
    ("ddpg", "hrse", {}),
])
def test_actor_policy_equals_jax(tmp_path, corridor, corridor_obs, algo, preset, over):
    mod, acfg, st = _agent(algo, preset, corridor, corridor_obs, **over)
    if acfg.normalize_obs:   # the statistics must matter for this test to mean anything
        assert float(np.abs(np.asarray(st.norm.mean)).max()) > 0.1
    pol = export.export_agent(corridor, algo, acfg, st, tmp_path / "p.npz", env_name="corridor")
    want = np.asarray(jax.jit(lambda o: mod.policy(acfg, st, o))(jnp.asarray(corridor_obs)))
    got = pol.action(corridor_obs)
    assert got.shape == want.shape == (N_ENVS * N_STEPS, 2)
    assert np.abs(got - want).max() < 1e-5
    # (v, w): the env's own mapping and the robot's limits
    from jaxnav.envs import nav
    lin, ang, _ = nav.action_to_command(jnp.asarray(want), corridor.config)
    v, w = pol(corridor_obs)
    assert np.abs(v - np.clip(np.asarray(lin), 0, corridor.robot.max_linear)).max() < 1e-5
    assert np.abs(w - np.clip(np.asarray(ang), -corridor.robot.max_angular, corridor.robot.max_angular)).max() < 1e-5
    assert isinstance(pol(corridor_obs[0]), tuple)


@pytest.mark.parametrize("algo, preset, stage", [("dqn", "parallel", 4), ("qrdqn", "robotis", 2)])
def test_q_policy_equals_jax(tmp_path, algo, preset, stage):
    env = jaxnav.make(f"robotis-stage{stage}")
    obs = recorded_observations(env, jax.random.PRNGKey(stage))
    mod, acfg, st = _agent(algo, preset, env, obs)
    pol = export.export_agent(env, algo, acfg, st, tmp_path / "q.npz", env_name=f"robotis-stage{stage}")
    from jaxnav.agents import dqn
    q = np.asarray(jax.jit(lambda o: dqn.q_values(acfg, st.q, o))(jnp.asarray(obs)))
    assert np.abs(pol.network(obs) - q).max() < 1e-5
    want = np.asarray(jax.jit(lambda o: mod.policy(acfg, st, o))(jnp.asarray(obs)))
    top2 = np.sort(q, -1)[:, -2:]
    clear = top2[:, 1] - top2[:, 0] > 1e-5          # no near-tie between the two best actions
    assert clear.mean() > 0.99
    assert np.array_equal(pol.action(obs)[clear], want[clear])
    v, w = pol(obs)
    assert np.allclose(v, env.config.linear_velocity)
    assert np.allclose(w[clear], ((5 - 1) / 2 - want[clear]) * 1.5 * 0.5)
    assert pol.meta["observation"]["kind"] == "robotis" and pol.obs_size == env.state_size


def test_export_run_dir_command(tmp_path, corridor, corridor_obs):
    """A real (short) training run -> `python -m jaxnav.export RUN --out` -> the same actions."""
    from jaxnav import trainer
    tcfg = trainer.TrainConfig(algo="ddpg", preset="parallel", num_envs=8, total_steps=8 * 60, chunk_steps=20)
    acfg = agents.make_config("ddpg", "parallel", learning_starts=64, batch_size=32, angle_inputs=(25,),
                              normalize_obs=True)
    res = trainer.train(corridor, tcfg, acfg, out_dir=str(tmp_path / "run"), progress=False, tensorboard=False,
                        env_name="corridor")
    assert int(res.carry.updates) > 0
    assert export.main([str(tmp_path / "run"), "--out", str(tmp_path / "policy.npz")]) == 0
    pol = policy_lib.load(tmp_path / "policy.npz")
    st = res.carry.agent
    want = np.asarray(jax.jit(lambda o: agents.get("ddpg").policy(acfg, st, o))(jnp.asarray(corridor_obs)))
    assert np.abs(pol.action(corridor_obs) - want).max() < 1e-5
    assert pol.meta["env"] == "corridor" and pol.meta["robot"] == "waffle_pi"
    assert pol.meta["network"]["angle_inputs"] == [25] and pol.meta["source"]["env_steps"] == 480
    assert pol.meta["observation"]["beams"] == 24 and pol.control_dt == pytest.approx(0.1)


def test_export_errors(tmp_path, capsys):
    assert export.main([str(tmp_path / "nowhere")]) == 2
    assert "no checkpoint.npz there" in capsys.readouterr().err
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "checkpoint.npz").write_bytes(b"not a zip")
    assert export.main([str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1
    with pytest.raises(policy_lib.PolicyFileError, match="no such policy file"):
        policy_lib.load(tmp_path / "missing.npz")
    with pytest.raises(policy_lib.PolicyFileError, match="not a shipped policy"):
        policy_lib.load("no-such-policy")
    with pytest.raises(policy_lib.PolicyFileError, match="not a policy file"):
        policy_lib.load(bad / "checkpoint.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(policy_lib.PolicyFileError, match="no header"):
        policy_lib.load(tmp_path / "other.npz")
    with pytest.raises(export.ExportError, match="not a TurtleBot3 navigation env"):
        export.layout_of(jaxnav.make("reward-shaping"))


def test_policy_import_leaves_jax_out(tmp_path, corridor, corridor_obs):
    mod, acfg, st = _agent("ddpg", "parallel", corridor, corridor_obs, angle_inputs=(25,))
    export.export_agent(corridor, "ddpg", acfg, st, tmp_path / "p.npz", env_name="corridor")
    np.save(tmp_path / "obs.npy", corridor_obs[:50])
    code = ("import sys, numpy as np, jaxnav.policy as P\n"
            f"pol = P.load({str(tmp_path / 'p.npz')!r})\n"
            f"v, w = pol(np.load({str(tmp_path / 'obs.npy')!r}))\n"
            "bad = [m for m in sys.modules if m.split('.')[0] in ('jax', 'jaxlib', 'mujoco', 'brax')]\n"
            "print(len(v), bad)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "50 []"


def test_lazy_package_keeps_the_env_api():
    """jaxnav/__init__ loads the env API on first use: make, list_envs, spaces still work."""
    code = ("import sys, jaxnav\nassert 'jax' not in sys.modules\n"
            "print(sorted(jaxnav.list_envs())[:1], jaxnav.spaces.Box.__name__, "
            "type(jaxnav.make('robotis-stage1')).__name__, 'jax' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "['biped'] Box RobotisEnv True"
    assert "Failed to import warp" not in out.stdout + out.stderr
