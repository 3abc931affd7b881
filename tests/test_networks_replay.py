"""MLP / critic shapes and init, normaliser statistics, Polyak averaging, replay ring."""
import numpy as np
import jax
import jax.numpy as jnp
import pytest

from jaxnav import networks as nets
from jaxnav import replay
from jaxnav.replay import uniform


def _count(tree):
    return sum(int(np.prod(x.shape)) for x in jax.tree.leaves(tree))


def test_study_actor_shape_and_output_range():
    actor = nets.actor_net(28, 2, (500, 500, 500))
    p = actor.init(jax.random.PRNGKey(0))
    assert [l["w"].shape for l in p] == [(28, 500), (500, 500), (500, 500), (500, 2)]
    x = 100.0 * jax.random.normal(jax.random.PRNGKey(1), (64, 28))
    a = actor.apply(p, x)
    assert a.shape == (64, 2)
    assert float(jnp.max(jnp.abs(a))) <= 1.0
    # small final layer: the untrained policy starts near zero action
    a0 = actor.apply(p, jax.random.normal(jax.random.PRNGKey(2), (64, 28)))
    assert float(jnp.max(jnp.abs(a0))) < 0.2


def test_study_critic_shape():
    critic = nets.Critic(28, 2, hidden=(500, 500), branch=500)
    p = critic.init(jax.random.PRNGKey(0))
    assert p["obs"]["w"].shape == (28, 500) and p["act"]["w"].shape == (2, 500)
    assert [l["w"].shape for l in p["trunk"]] == [(1000, 500), (500, 500), (500, 1)]
    expected = 28 * 500 + 500 + 2 * 500 + 500 + 1000 * 500 + 500 + 500 * 500 + 500 + 500 + 1
    assert _count(p) == expected
    q = critic.apply(p, jnp.ones((7, 28)), jnp.zeros((7, 2)))
    assert q.shape == (7,)
    # the action branch is linear: Q must actually depend on the action
    q2 = critic.apply(p, jnp.ones((7, 28)), jnp.ones((7, 2)))
    assert float(jnp.max(jnp.abs(q2 - q))) > 0


def test_plain_critic_and_layernorm():
    critic = nets.Critic(5, 2, hidden=(16, 16), layer_norm=True)
    p = critic.init(jax.random.PRNGKey(0))
    assert "ln" in p["trunk"][0] and "ln" not in p["trunk"][-1]
    assert p["trunk"][0]["w"].shape == (7, 16)
    # LayerNorm makes hidden features invariant to input scaling (no bias on layer 0 yet)
    mlp = nets.MLP(4, (8,), 3, layer_norm=True, final_scale=None)
    mp = mlp.init(jax.random.PRNGKey(3))
    x = jax.random.normal(jax.random.PRNGKey(4), (5, 4))
    np.testing.assert_allclose(np.asarray(mlp.apply(mp, x)), np.asarray(mlp.apply(mp, 10 * x)), atol=1e-4)
    mlp_nl = nets.MLP(4, (8,), 3, layer_norm=False, final_scale=None)
    mp2 = mlp_nl.init(jax.random.PRNGKey(3))
    assert not np.allclose(np.asarray(mlp_nl.apply(mp2, x)), np.asarray(mlp_nl.apply(mp2, 10 * x)), atol=1e-4)


def test_unknown_activation_raises():
    with pytest.raises(ValueError, match="unknown activation"):
        nets.MLP(2, (3,), 1, activation="swishy").apply(nets.MLP(2, (3,), 1).init(jax.random.PRNGKey(0)), jnp.ones(2))


def test_normaliser_matches_numpy_over_uneven_batches():
    rng = np.random.default_rng(0)
    data = rng.normal(3.0, 2.0, size=(1000, 4)) * np.array([1, 10, 0.1, 1])
    st = nets.norm_init(4)
    upd = jax.jit(nets.norm_update)
    for lo, hi in [(0, 1), (1, 100), (100, 357), (357, 1000)]:
        st = upd(st, jnp.asarray(data[lo:hi], jnp.float32))
    np.testing.assert_allclose(float(st.count), 1000)
    np.testing.assert_allclose(np.asarray(st.mean), data.mean(0), rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(np.asarray(nets.norm_std(st)), data.std(0), rtol=1e-3)
    z = nets.normalize(st, jnp.asarray(data, jnp.float32))
    np.testing.assert_allclose(np.asarray(z).mean(0), 0.0, atol=1e-3)
    np.testing.assert_allclose(np.asarray(z).std(0), 1.0, atol=1e-3)
    # before any data: identity
    np.testing.assert_array_equal(np.asarray(nets.normalize(nets.norm_init(2), jnp.array([3.0, -4.0]))), [3.0, -4.0])


def test_polyak():
    t = {"a": jnp.zeros(3), "b": [jnp.ones(2)]}
    o = {"a": jnp.ones(3), "b": [jnp.zeros(2)]}
    r = nets.polyak(t, o, 0.01)
    np.testing.assert_allclose(np.asarray(r["a"]), 0.01)
    np.testing.assert_allclose(np.asarray(r["b"][0]), 0.99)
    np.testing.assert_array_equal(np.asarray(nets.polyak(t, o, 1.0)["a"]), 1.0)


def _example():
    return replay.Transition(obs=jnp.zeros(3), action=jnp.zeros(2), reward=jnp.zeros(()),
                             next_obs=jnp.zeros(3), terminated=jnp.zeros(()), truncated=jnp.zeros(()))


def _batch(start, n):
    i = jnp.arange(start, start + n, dtype=jnp.float32)
    return replay.Transition(obs=jnp.stack([i] * 3, 1), action=jnp.stack([i, -i], 1), reward=i,
                             next_obs=jnp.stack([i + 0.5] * 3, 1),
                             terminated=(i % 2 == 0).astype(jnp.float32),
                             truncated=(i % 3 == 0).astype(jnp.float32))


def test_replay_ring_wraps_and_keeps_fields_apart():
    buf = uniform.init(_example(), capacity=10)
    add = jax.jit(uniform.add_batch)
    buf = add(buf, _batch(0, 4))
    assert int(buf.size) == 4 and int(buf.pos) == 4
    buf = add(buf, _batch(4, 4))
    buf = add(buf, _batch(8, 4))  # wraps: 8, 9 at the end; 10, 11 overwrite slots 0, 1
    assert int(buf.size) == 10 and int(buf.pos) == 2
    np.testing.assert_array_equal(np.asarray(buf.data.reward), [10, 11, 2, 3, 4, 5, 6, 7, 8, 9])
    np.testing.assert_array_equal(np.asarray(buf.data.terminated), [(r % 2 == 0) for r in buf.data.reward])
    np.testing.assert_array_equal(np.asarray(buf.data.truncated), [(r % 3 == 0) for r in buf.data.reward])
    np.testing.assert_array_equal(np.asarray(buf.data.next_obs[:, 0]), np.asarray(buf.data.reward) + 0.5)


def test_replay_sample_uniform_over_filled_part_only():
    buf = uniform.init(_example(), capacity=100)
    buf = uniform.add_batch(buf, _batch(0, 5))
    s = jax.jit(uniform.sample, static_argnums=2)(buf, jax.random.PRNGKey(0), 4000)
    r = np.asarray(s.reward)
    assert set(np.unique(r)) == {0, 1, 2, 3, 4}  # never an empty slot
    counts = np.bincount(r.astype(int), minlength=5)
    assert counts.min() > 700 and counts.max() < 900  # 800 expected each
    # rows stay consistent: a sampled transition is one stored transition
    np.testing.assert_array_equal(np.asarray(s.obs[:, 0]), r)
    np.testing.assert_array_equal(np.asarray(s.action[:, 1]), -r)


def test_replay_rejects_oversized_insert():
    buf = uniform.init(_example(), capacity=3)
    with pytest.raises(ValueError, match="capacity"):
        uniform.add_batch(buf, _batch(0, 4))
    with pytest.raises(ValueError):
        uniform.init(_example(), capacity=0)
