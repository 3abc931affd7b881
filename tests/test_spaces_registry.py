"""Spaces (Box / Discrete), the env registry, task outcomes and the discrete-action wrapper."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav
from jaxnav import spaces
from jaxnav.envs import base, nav, wrappers


@pytest.fixture(scope="module")
def corridor():
    return jaxnav.make("corridor")


# ---------------------------------------------------------------------------- spaces

def test_box_samples_inside_and_is_jit_static():
    box = spaces.Box(-1.0, 1.0, (3,))
    hash(box)  # frozen: usable as a static jit argument

    @jax.jit
    def draw(key):
        return box.sample(key, (500,))

    x = np.asarray(draw(jax.random.PRNGKey(0)))
    assert x.shape == (500, 3) and x.dtype == np.float32
    assert x.min() >= -1.0 and x.max() <= 1.0 and x.min() < -0.95 and x.max() > 0.95
    assert bool(box.contains(x)) and not bool(box.contains(x * 1.5)) and not bool(box.contains(x[:, :2]))
    sample = jax.jit(lambda s, k: s.sample(k), static_argnums=0)
    assert sample(box, jax.random.PRNGKey(1)).shape == (3,)


def test_box_scalar_bounds_draw_what_jax_uniform_draws():
    box = spaces.Box(-1.0, 1.0, (2,))
    k = jax.random.PRNGKey(4)
    np.testing.assert_array_equal(np.asarray(box.sample(k, (7,))),
                                  np.asarray(jax.random.uniform(k, (7, 2), minval=-1.0, maxval=1.0)))


def test_box_per_element_and_unbounded():
    box = spaces.Box([0.0, -2.0], [1.0, 2.0], (2,))
    assert box.low == (0.0, -2.0) and box.size == 2
    x = np.asarray(box.sample(jax.random.PRNGKey(0), (2000,)))
    assert x[:, 0].min() >= 0 and x[:, 0].max() <= 1 and x[:, 1].min() >= -2 and x[:, 1].max() <= 2
    assert x[:, 1].min() < -1.8
    free = spaces.Box(-math.inf, math.inf, (4,))
    y = np.asarray(free.sample(jax.random.PRNGKey(1), (4000,)))
    assert np.isfinite(y).all() and 0.9 < y.std() < 1.1 and not free.bounded
    half = spaces.Box(0.0, math.inf, ())
    z = np.asarray(half.sample(jax.random.PRNGKey(2), (4000,)))
    assert z.min() >= 0 and 0.9 < z.mean() < 1.1


@pytest.mark.parametrize("kw,msg", [
    (dict(low=1.0, high=0.0, shape=(2,)), "low <= high"),
    (dict(low=[0.0, 0.0, 0.0], high=1.0, shape=(2,)), "does not fit"),
    (dict(low=0.0, high=1.0, shape=(2,), dtype="int32"), "float type"),
    (dict(low=0.0, high=1.0, shape=(2,), one_sided=(2,)), "out of range"),
])
def test_bad_boxes_raise(kw, msg):
    with pytest.raises(ValueError, match=msg):
        spaces.Box(**kw)


def test_discrete_samples_every_choice_and_contains():
    d = spaces.Discrete(5)
    hash(d)
    a = np.asarray(jax.jit(lambda k: d.sample(k, (4000,)))(jax.random.PRNGKey(0)))
    assert a.dtype == np.int32 and set(a.tolist()) == set(range(5))
    assert bool(d.contains(a)) and not bool(d.contains(a + 1)) and not bool(d.contains(a.astype(np.float32)))
    assert d.shape == () and d.size == 5 and spaces.zeros(d).dtype == jnp.int32
    with pytest.raises(ValueError, match="n >= 1"):
        spaces.Discrete(0)
    assert spaces.kind(d) == "discrete" and spaces.kind(spaces.Box(0.0, 1.0, ())) == "continuous"


# ---------------------------------------------------------------------------- registry

class _Counter(base.JaxnavEnv):
    """A trivial registered task: the state counts steps; action Discrete(n)."""
    outcomes = base.TaskOutcomes(events=(("done", "reached"),), otherwise="timeout", goal="done")

    def __init__(self, n: int = 3, goal: int = 4):
        self.n, self.goal = n, goal

    observation_space = property(lambda self: spaces.Box(-math.inf, math.inf, (1,)))
    action_space = property(lambda self: spaces.Discrete(self.n))
    dt = property(lambda self: 1.0)
    episode_length = property(lambda self: 10)

    def reset(self, rng):
        raise NotImplementedError  # never stepped here

    step = reset


def test_register_make_list_and_default_config():
    jaxnav.register("test-counter", _Counter, goal=7)
    try:
        assert "test-counter" in jaxnav.list_envs()
        env = jaxnav.make("test-counter", n=4)
        assert (env.n, env.goal) == (4, 7) and env.action_size == 4 and env.observation_size == 1
        assert jaxnav.default_config("test-counter") == {"goal": 7}
        with pytest.raises(ValueError, match=r"unknown override\(s\) \['size'\].*\['goal', 'n'\]"):
            jaxnav.make("test-counter", size=3)
        with pytest.raises(ValueError, match="already registered"):
            jaxnav.register("test-counter", _Counter)
        jaxnav.register("test-counter", _Counter, replace=True)
        assert jaxnav.make("test-counter").goal == 4
    finally:
        jaxnav.envs.unregister("test-counter")
    assert "test-counter" not in jaxnav.list_envs()
    with pytest.raises(ValueError, match="unknown env 'test-counter'"):
        jaxnav.make("test-counter")


def test_registered_config_entries_and_dotted_overrides():
    cfg = jaxnav.default_config("maze")
    assert isinstance(cfg, nav.NavConfig) and cfg.world == "maze"
    # a lazily imported entry, the same class under another name with other defaults
    jaxnav.register("test-maze-burger", "jaxnav.envs.nav:NavEnv", "jaxnav.envs.nav:NavConfig", world="maze",
                    robot="burger")
    try:
        env = jaxnav.make("test-maze-burger", **{"lidar.num_beams": 8, "lidar.noise_sigma": 0.0})
        assert env.config.robot == "burger" and env.lidar_config.num_beams == 8
        assert env.lidar_config.angle_min == -1.5707  # the rest of the preset kept
        assert env.observation_space.shape == (12,)
        with pytest.raises(ValueError, match="valid overrides"):
            jaxnav.make("test-maze-burger", **{"lidar.beams": 8})
        with pytest.raises(ValueError, match="not a nested config"):
            jaxnav.make("test-maze-burger", **{"robot.size": 8})
    finally:
        jaxnav.envs.unregister("test-maze-burger")


def test_world_task_data_comes_from_the_world_file(tmp_path, corridor):
    maze = jaxnav.make("maze")
    assert corridor.start_pose == maze.start_pose == (0.0, 0.0, math.pi)
    assert corridor.target_rule == nav.TargetRule((14.0, -14.0), (0.0,), (5.0, 3.0))
    assert maze.target_rule == nav.TargetRule((12.0, -12.0), (12.0, -12.0), (5.0, 5.0))
    # a user world states none: the error says what to pass; passing both builds the env
    world = tmp_path / "box.xml"
    world.write_text('<mujoco><worldbody><geom type="plane" size="5 5 0.1"/>'
                     '<geom type="box" size="0.5 0.5 0.5" pos="2 0 0.5"/></worldbody></mujoco>')
    with pytest.raises(ValueError, match="start_pose"):
        jaxnav.make("corridor", world=str(world))
    env = jaxnav.make("corridor", world=str(world), start_pose=(0, 0, 0),
                      target_rule=nav.TargetRule((3.0,), (0.0, 1.0, 2.0), (0.0, 0.0)))
    t = np.asarray(jax.jit(jax.vmap(lambda k: env.reset(k).info["target"]))(jax.random.split(jax.random.PRNGKey(0), 300)))
    assert set(np.round(t[:, 0], 5).tolist()) == {3.0} and set(np.round(t[:, 1], 5).tolist()) == {0.0, 1.0, 2.0}


def test_nav_env_states_its_contract(corridor):
    env = corridor
    assert env.action_space == spaces.Box(-1.0, 1.0, (2,), one_sided=(1,))
    assert env.observation_space.shape == (28,) and env.episode_length == 500 and env.dt == 0.1
    assert env.outcomes.names == ("success", "collision", "timeout") and env.outcomes.metrics == ("arrive", "crash")
    s = jax.jit(env.reset)(jax.random.PRNGKey(0))
    np.testing.assert_allclose(np.asarray(env.position(s)), [0.0, 0.0], atol=1e-6)
    assert env.target_position(s).shape == (2,)
    benv = jaxnav.envs.wrap_for_training(env, 4)
    assert benv.action_space == env.action_space and benv.unwrapped is env
    assert base.episode_length(benv) == 500


def test_task_outcomes_validate():
    with pytest.raises(ValueError, match="distinct"):
        base.TaskOutcomes(events=(("a", "x"), ("a", "y")))
    with pytest.raises(ValueError, match="goal"):
        base.TaskOutcomes(events=(("a", "x"),), goal="b")
    assert base.BALANCE.names == ("fell", "survived") and base.BALANCE.goal == "survived"


def test_plain_brax_env_gets_brax_conventions():
    from brax.envs.base import Env

    class Plain(Env):
        observation_size = 3
        action_size = 2
        backend = "jax"
        reset = step = None

    p = Plain()
    assert base.action_space(p) == spaces.Box(-1.0, 1.0, (2,)) and base.observation_space(p).shape == (3,)
    assert base.outcomes(p) == base.UNDECLARED and base.episode_length(p) is None
    with pytest.raises(ValueError, match="episode_length"):
        wrappers.wrap_for_training(p, 2)


def test_discrete_action_wrapper_applies_the_table():
    env = jaxnav.make("corridor", **{"lidar.noise_sigma": 0.0})
    table = np.array([[0.0, 1.0], [1.0, -1.0], [-1.0, 0.0]], np.float32)
    denv = wrappers.DiscreteActions(env, table)
    assert denv.action_space == spaces.Discrete(3) and denv.action_size == 3
    s = jax.jit(env.reset)(jax.random.PRNGKey(0))
    step, dstep = jax.jit(env.step), jax.jit(denv.step)
    for i in range(3):
        a = step(s, jnp.asarray(table[i]))
        b = dstep(s, jnp.int32(i))
        np.testing.assert_array_equal(np.asarray(a.obs), np.asarray(b.obs))
    benv = jaxnav.envs.wrap_for_training(denv, 8)
    st = jax.jit(benv.step)(jax.jit(benv.reset)(jax.random.PRNGKey(1)), jnp.arange(8, dtype=jnp.int32) % 3)
    assert st.obs.shape == (8, 28)
    with pytest.raises(ValueError, match="action table"):
        wrappers.DiscreteActions(env, np.zeros((3, 3)))
    with pytest.raises(ValueError, match="leaves"):
        wrappers.DiscreteActions(env, np.full((2, 2), 2.0))
