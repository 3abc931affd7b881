"""jaxnav.gym: the Gymnasium adapters pass Gymnasium's checker, give the jaxnav env's own trajectory for
a seed, follow next-step autoreset exactly as `wrap_for_training` steps, and reject bad input with
Gymnasium's errors. The stable-baselines3 checks are in test_gym_sb3.py (slow: SB3 needs torch, which
the test extra leaves out)."""
import pathlib
import re
import sys
import warnings

import gymnasium
import jax
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import jaxnav
import jaxnav.gym as jgym
from helpers import batch, corridor, toy  # noqa: F401  (shared fixtures)

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"
# a corridor whose episodes end soon, both ways: a short time limit and a crash radius just under the
# start pose's nearest beam (1.65 m), so random driving crashes within a few steps now and then
SHORT = dict(episode_length=12, crash_range=1.45)


def _quiet_check(env):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    # the navigation observation is unbounded (distance, angle, speeds): gymnasium says so; nothing else
    others = [str(w.message) for w in caught if "infinity" not in str(w.message)]
    assert not others, others


def test_gymnasium_check_env_corridor(corridor):
    assert isinstance(corridor.unwrapped, jgym.JaxnavGymEnv)
    _quiet_check(corridor.unwrapped)


def test_gymnasium_check_env_maze_and_discrete_toy(toy):
    _quiet_check(gymnasium.make("jaxnav/maze-v0").unwrapped)
    env = gymnasium.make(f"jaxnav/{toy}-v0").unwrapped
    assert env.action_space == gymnasium.spaces.Discrete(3, dtype=np.int32)
    assert env.observation_space == gymnasium.spaces.Box(0.0, 1.0, (7,), np.float32)
    _quiet_check(env)


def test_spaces_follow_the_env():
    env = jaxnav.make("corridor")
    box = jgym.to_gymnasium_space(env.action_space)
    assert box == gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)
    obs = jgym.to_gymnasium_space(env.observation_space)
    assert obs.shape == (28,) and obs.dtype == np.float32 and np.all(np.isinf(obs.low))
    assert jgym.seed_key(123).tolist() == jax.random.PRNGKey(123).tolist()
    assert jgym.seed_key(2 ** 40 + 5).tolist() == [2 ** 8, 5]


def test_same_seed_same_trajectory_as_the_jaxnav_env():
    """Observations, rewards, both flags and the metrics, step by step, against env.reset / env.step called
    directly (time limit counted here), over several episodes: seeded, then unseeded resets."""
    genv = jgym.make("corridor", **SHORT)
    env = jaxnav.make("corridor", **SHORT)
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    rng = np.random.default_rng(0)
    obs, info = genv.reset(seed=7)
    state, t = reset(jax.random.PRNGKey(7)), 0
    np.testing.assert_array_equal(obs, np.asarray(state.obs))
    outcomes = []
    for _ in range(60):
        action = rng.uniform(-1, 1, 2).astype(np.float32)
        obs, reward, terminated, truncated, info = genv.step(action)
        state, t = step(state, action), t + 1
        want_term = bool(state.done > 0)
        np.testing.assert_allclose(obs, np.asarray(state.obs), rtol=1e-6, atol=1e-6)
        assert reward == pytest.approx(float(state.reward), rel=1e-6, abs=1e-5)
        assert (terminated, truncated) == (want_term, t >= SHORT["episode_length"] and not want_term)
        for name, value in state.metrics.items():
            assert info[name] == pytest.approx(float(value), rel=1e-6, abs=1e-6), name
        if terminated or truncated:
            want = "collision" if state.metrics["crash"] > 0 else "success" if state.metrics["arrive"] > 0 \
                else "timeout"
            assert info["outcome"] == want and info["is_success"] == (want == "success")
            outcomes.append(want)
            obs, _ = genv.reset()                        # no seed: the env's own next key
            state, t = reset(state.info["rng"]), 0
            np.testing.assert_array_equal(obs, np.asarray(state.obs))
        else:
            assert "outcome" not in info
    assert "collision" in outcomes and "timeout" in outcomes, outcomes   # both kinds of ending were checked


def test_vector_env_is_next_step_autoreset_of_wrap_for_training(batch):
    """make_vec == wrap_for_training's batch with Gymnasium's next-step autoreset: the step that ends an
    episode returns its last observation; the next one ignores the action, returns the fresh episode's first
    observation (the reset wrap_for_training does on the same key), reward 0, no flags."""
    n, length, _, reset, step = batch
    venv = jgym.make_vec("corridor", n, episode_length=length)
    assert venv.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.NEXT_STEP
    assert venv.observation_space.shape == (n, 28) and venv.action_space.shape == (n, 2)
    obs, infos = venv.reset(seed=3)
    state = reset(jax.random.PRNGKey(3))
    np.testing.assert_array_equal(obs, np.asarray(state.obs))
    assert not obs.flags.writeable   # zero-copy view of the jitted output
    rng = np.random.default_rng(1)
    for k in range(1, 2 * length + 3):
        action = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
        obs, reward, terminated, truncated, infos = venv.step(action)
        if k % (length + 1) == 0:   # the autoreset step: state.obs already holds the new episode
            np.testing.assert_array_equal(obs, np.asarray(state.obs))
            assert not terminated.any() and not truncated.any() and np.all(reward == 0)
            continue
        state = step(state, action)
        ended = np.asarray(state.done) > 0
        seen = np.asarray(state.info["next_obs"])
        np.testing.assert_allclose(obs, seen, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(reward, np.asarray(state.reward), rtol=1e-6, atol=1e-5)
        np.testing.assert_array_equal(truncated, np.asarray(state.info["truncated"]) > 0)
        np.testing.assert_array_equal(terminated | truncated, ended)
        np.testing.assert_allclose(infos["distance"], np.asarray(state.metrics["distance"]), rtol=1e-6)
        assert infos["_distance"].all()
        if ended.any():
            assert list(infos["outcome"][ended]) == ["timeout"] * int(ended.sum())
            np.testing.assert_array_equal(infos["_outcome"], ended)
        assert ended.all() == (k % (length + 1) == length)   # every env times out together here
    venv.close()


def test_registered_for_every_env_and_later_ones(toy):
    for name in jaxnav.list_envs():
        assert jgym.env_id(name) in gymnasium.registry, name
    assert gymnasium.make("jaxnav/corridor-v0", episode_length=7).unwrapped.episode_length == 7
    jaxnav.register("toy-line-copy", jaxnav.envs._REGISTRY[toy].factory)
    try:
        env = gymnasium.make("jaxnav/toy-line-copy-v0")
        obs, _ = env.reset(seed=0)
        assert obs.argmax() == 3
    finally:
        jaxnav.envs.unregister("toy-line-copy")
    assert "jaxnav/toy-line-copy-v0" not in gymnasium.registry


def test_discrete_toy_steps_and_ends(toy):
    env = jgym.make(toy)
    obs, _ = env.reset(seed=0)
    for k in range(3):
        obs, reward, terminated, truncated, info = env.step(np.int64(2))   # SB3 hands numpy integers
    assert terminated and not truncated and info["outcome"] == "reached" and info["is_success"] is True
    assert reward == pytest.approx(0.99)


# ------------------------------------------------------------------ bad input
def test_step_before_reset_raises(corridor):
    fresh = jgym.JaxnavGymEnv(corridor.unwrapped.env)
    with pytest.raises(gymnasium.error.ResetNeeded, match=r"step\(\) before calling env.reset\(\)"):
        fresh.step(np.zeros(2, np.float32))
    venv = jgym.JaxnavVectorEnv(corridor.unwrapped.env, 2)
    with pytest.raises(gymnasium.error.ResetNeeded):
        venv.step(np.zeros((2, 2), np.float32))
    with pytest.raises(gymnasium.error.ResetNeeded, match="before calling `env.reset"):
        jgym.JaxnavGymEnv(corridor.unwrapped.env, render_mode="rgb_array").render()


@pytest.mark.parametrize("action, match", [
    (np.zeros(3, np.float32), r"shape \(3,\).*expected shape \(2,\)"),
    (np.zeros((1, 2), np.float32), r"shape \(1, 2\)"),
    (np.array([0.0, 1.5], np.float32), r"outside the action space.*element \(1,\) = 1.5 is not within \[-1.0, 1.0\]"),
    (np.array([np.nan, 0.0]), r"outside the action space"),
    (np.array(["a", "b"]), r"dtype <U1"),
])
def test_bad_actions_raise_invalid_action(corridor, action, match):
    env = corridor.unwrapped
    env.reset(seed=0)
    with pytest.raises(gymnasium.error.InvalidAction, match=match) as err:
        env.step(action)
    assert isinstance(err.value, ValueError)


def test_bad_input_discrete_vector_and_names(toy):
    env = jgym.make(toy)
    env.reset(seed=0)
    with pytest.raises(jgym.InvalidAction, match=r"valid actions are 0 \.\. 2"):
        env.step(3)
    with pytest.raises(jgym.InvalidAction, match="integer"):
        env.step(1.0)
    venv = jgym.make_vec(toy, 3)
    venv.reset(seed=0)
    with pytest.raises(jgym.InvalidAction, match=r"for 3 envs: expected integer\(s\) of shape \(3,\)"):
        venv.step(np.array([0, 1]))
    with pytest.raises(ValueError, match=r"reset\(seed=...\) got 2 seeds for 3 envs"):
        venv.reset(seed=[1, 2])
    with pytest.raises(ValueError, match=r"unknown env 'nope': registered envs are \["):
        jgym.make("nope")
    with pytest.raises(gymnasium.error.NameNotFound):
        gymnasium.make("jaxnav/nope-v0")
    with pytest.raises(gymnasium.error.UnsupportedMode, match=r"valid render modes are \[None\]"):
        jgym.make(toy, render_mode="rgb_array")   # the toy states no robot position
    with pytest.raises(ValueError, match="num_envs must be an integer >= 1"):
        jgym.make_vec(toy, 0)
    with pytest.raises(ValueError, match=r"takes no reset options, got \['start'\]"):
        env.reset(options={"start": 1})


def test_missing_gymnasium_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "gymnasium", None)
    monkeypatch.delitem(sys.modules, "jaxnav.gym")
    with pytest.raises(ImportError, match=r"pip install 'jaxnav\[gym\]'"):
        import jaxnav.gym  # noqa: F401


# ------------------------------------------------------------------ rendering
def _robot_centroid(frame):
    """Mean (column, row) of the pixels drawn in the robot's colour."""
    from jaxnav.render import ROBOT_COLOR
    near = np.abs(frame.astype(np.float32) - np.array(ROBOT_COLOR) * 255).max(-1) < 40
    rows, cols = np.nonzero(near)
    assert len(rows) > 0, "no robot pixel in the frame"
    return np.array([cols.mean(), rows.mean()])


def test_rgb_array_frames_follow_the_robot(corridor):
    # a second adapter over the same jaxnav env shares its compiled step
    env = gymnasium.wrappers.RenderCollection(jgym.JaxnavGymEnv(corridor.unwrapped.env, render_mode="rgb_array"))
    env.reset(seed=0)
    for _ in range(25):   # straight ahead at full speed: 0.65 m toward -x (the start pose faces pi)
        env.step(np.array([0.0, 1.0], np.float32))
    frames = env.render()
    assert len(frames) == 26
    first, last = frames[0], frames[-1]
    assert first.dtype == np.uint8 and first.ndim == 3 and first.shape[2] == 3
    assert first.shape[0] % 16 == 0 and first.shape[1] % 16 == 0 and max(first.shape) == 640
    renderer = env.unwrapped._renderer
    state = env.unwrapped.state
    x, y = (float(v) for v in env.unwrapped.env.position(state))
    assert x == pytest.approx(-0.65, abs=0.01)
    for frame, (px, py) in ((first, renderer.pixel(0.0, 0.0)), (last, renderer.pixel(x, y))):
        np.testing.assert_allclose(_robot_centroid(frame), [px, py], atol=2.0)
    moved = _robot_centroid(first) - _robot_centroid(last)
    assert moved[0] == pytest.approx(0.65 * renderer.scale, abs=2.0) and abs(moved[1]) < 2.0
    # the beams (green, thin: antialiased onto white) and the target (red) are drawn too
    r, g, b = (last[..., i].astype(np.int32) for i in range(3))
    assert ((g > r + 40) & (g > b + 40)).sum() > 100 and ((r > g + 80) & (r > b + 80)).sum() > 10
    env.close()


# ------------------------------------------------------------------ the README section
def readme_blocks() -> list[str]:
    text = README.read_text()
    section = text[text.index("## Use from Gymnasium / SB3"):]
    section = section[:section.index("\n## ", 1)]
    return re.findall(r"```python\n(.*?)```", section, re.S)


def test_readme_gymnasium_block_runs_as_written():
    blocks = [b for b in readme_blocks() if "stable_baselines3" not in b]
    assert len(blocks) == 1
    scope = {}
    exec(compile(blocks[0], "README.md (Use from Gymnasium / SB3)", "exec"), scope)
    envs = scope["envs"]
    assert isinstance(envs.unwrapped, jgym.JaxnavVectorEnv) and scope["obs"].shape == (64, 28)
    assert scope["rewards"].shape == (64,) and np.isfinite(scope["rewards"]).all()
