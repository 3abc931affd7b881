"""jaxnav.gym with stable-baselines3: SB3's own env checker, the SB3 VecEnv against `wrap_for_training`
step by step, and the README's SB3 example run as written.

SB3 and torch are in the `test` extra (CI runs these); without SB3 these tests fail (they are not skipped).
"""
import warnings

import gymnasium
import jax
import numpy as np
import pytest

import jaxnav.gym as jgym
from helpers import batch, corridor, toy  # noqa: F401  (shared fixtures)

try:
    import stable_baselines3  # noqa: F401
except ImportError:  # a missing dependency fails the tests, it does not skip them
    stable_baselines3 = None


@pytest.fixture(autouse=True)
def _needs_sb3():
    if stable_baselines3 is None:
        pytest.fail("stable-baselines3 is not installed: pip install -e '.[test]'")


def test_sb3_check_env(corridor, toy):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env
    for env in (corridor.unwrapped, gymnasium.make(f"jaxnav/{toy}-v0").unwrapped):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            sb3_check_env(env)
        assert not [str(w.message) for w in caught if "infinity" not in str(w.message)]


def test_sb3_vec_env_is_wrap_for_training(batch):
    n, length, _, reset, step = batch
    venv = jgym.make_sb3_vec("corridor", n, episode_length=length)
    venv.seed(3)
    obs = venv.reset()
    state = reset(jax.random.PRNGKey(3))
    np.testing.assert_array_equal(obs, np.asarray(state.obs))
    rng = np.random.default_rng(1)
    for k in range(1, length + 2):
        action = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
        obs, reward, dones, infos = venv.step(action)
        state = step(state, action)
        np.testing.assert_allclose(obs, np.asarray(state.obs), rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(reward, np.asarray(state.reward), rtol=1e-6, atol=1e-5)
        np.testing.assert_array_equal(dones, np.asarray(state.done) > 0)
        assert dones.all() == (k == length)
        for i in np.flatnonzero(dones):
            np.testing.assert_allclose(infos[i]["terminal_observation"], np.asarray(state.info["next_obs"][i]),
                                       rtol=1e-6, atol=1e-6)
            assert infos[i]["TimeLimit.truncated"] and infos[i]["outcome"] == "timeout"
            assert infos[i]["is_success"] is False


def test_readme_sb3_example_runs_as_written(capsys):
    from test_gym import readme_blocks
    (block,) = [b for b in readme_blocks() if "stable_baselines3" in b]
    assert len(block.strip().splitlines()) <= 16
    scope = {}
    exec(compile(block, "README.md (SB3 example)", "exec"), scope)
    assert scope["model"].num_timesteps >= 640 and scope["model"].replay_buffer.size() > 0
    assert isinstance(scope["env"].unwrapped, jgym.JaxnavGymEnv)
    # the example plays one episode to its end and prints its outcome and final distance (one line)
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 1, lines
    outcome, distance = lines[0].split()
    info = scope["info"]
    assert scope["terminated"] or scope["truncated"]
    assert outcome in ("success", "collision", "timeout") and outcome == info["outcome"], lines
    assert float(distance) == round(info["distance"], 2) and float(distance) >= 0.0
