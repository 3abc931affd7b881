"""Demonstration replay (jaxnav.replay.demos, mixed, prioritized) and the agents' LfD options.

Buffers: demonstrations survive any number of agent inserts (both modes);
the mixed sampler takes exactly round(f * B) demos and anneals f linearly;
prioritized sampling frequencies follow p^alpha; importance weights and the
study's priority formula on hand-computed cases; everything runs under jit.
Agents: importance-weighted critic loss, per-sample TD errors / Q(s, pi(s)),
Q-filtered behaviour cloning. Trainer: a short run with demonstrations.
"""
import dataclasses

import numpy as np
import jax
import jax.numpy as jnp
import pytest

from jaxnav import agents, spaces
from jaxnav.agents import ddpg, td3
from jaxnav.replay import Transition
from jaxnav.replay import demos as dr
from jaxnav.trainer.loop import update_step

OBS, ACT = 3, 2


def _example():
    return Transition(jnp.zeros((OBS,)), jnp.zeros((ACT,)), jnp.zeros(()), jnp.zeros((OBS,)),
                      jnp.zeros(()), jnp.zeros(()))


def _batch(n, tag, start=0):
    """n transitions; reward = tag (1 for demos, 0 for agent), obs[0] a serial number."""
    serial = jnp.arange(start, start + n, dtype=jnp.float32)
    obs = jnp.stack([serial, jnp.full((n,), tag, jnp.float32), jnp.zeros(n)], 1)
    return Transition(obs, jnp.full((n, ACT), 0.1 * tag), jnp.full((n,), float(tag)), obs + 1,
                      jnp.zeros(n), jnp.zeros(n))


def _demo_slots(state):
    if isinstance(state, dr.MixedState):
        return state.demo.data
    n = int(state.n_demo)
    return jax.tree.map(lambda x: x[:n], state.data)


@pytest.mark.parametrize("preset", ["mixed", "hrse"])
def test_demos_survive_any_number_of_agent_inserts(preset):
    cfg = dr.make_config(preset)
    demos = _batch(37, 1)
    st = dr.init(cfg, _example(), 50, demos)
    assert int(st.size) == 37
    add = jax.jit(dr.add_batch)
    for i in range(40):  # 640 agent transitions into 50 agent slots
        st = add(st, _batch(16, 0, start=1000 + 16 * i))
        assert int(st.size) == min(37 + 16 * (i + 1), 37 + 50)
    for got, want in zip(jax.tree.leaves(_demo_slots(st)), jax.tree.leaves(demos)):
        np.testing.assert_array_equal(np.asarray(got), np.asarray(want))
    # the agent part holds the 50 newest agent transitions
    agent_obs = st.agent.data.obs if preset == "mixed" else st.data.obs[37:]
    assert sorted(np.asarray(agent_obs[:, 0]).tolist()) == list(range(1000 + 640 - 50, 1000 + 640))
    # and every sample is either an intact demo or an agent transition, flagged correctly
    batch, smp = dr.sample(cfg, st, jax.random.PRNGKey(0), 256)
    np.testing.assert_array_equal(np.asarray(batch.reward), np.asarray(smp.is_demo))
    assert 0 < float(smp.is_demo.mean()) < 1


def test_insert_larger_than_agent_capacity_is_refused():
    st = dr.init(dr.make_config("hrse"), _example(), 8, _batch(5, 1))
    with pytest.raises(ValueError, match="capacity 8"):
        dr.add_batch(st, _batch(9, 0))


@pytest.mark.parametrize("frac", [0.5, 0.125, 0.3, 0.0, 1.0])
def test_mixed_sampler_takes_exactly_the_demo_fraction(frac):
    cfg = dr.make_config("mixed", demo_fraction=frac)
    st = dr.add_batch(dr.init(cfg, _example(), 100, _batch(20, 1)), _batch(60, 0))
    batch, smp = jax.jit(lambda s, k: dr.sample(cfg, s, k, 64))(st, jax.random.PRNGKey(1))
    assert int(smp.is_demo.sum()) == round(frac * 64)
    np.testing.assert_array_equal(np.asarray(batch.reward), np.asarray(smp.is_demo))
    np.testing.assert_array_equal(np.asarray(smp.weight), 1.0)
    # uniform within each buffer: over many batches every demo and agent entry shows up
    if 0 < frac < 1:
        _, smp = jax.jit(jax.vmap(lambda k: dr.sample(cfg, st, k, 64)))(
            jax.random.split(jax.random.PRNGKey(2), 400))
        d = np.asarray(smp.index)[np.asarray(smp.is_demo) > 0]
        a = np.asarray(smp.index)[np.asarray(smp.is_demo) == 0]
        assert set(d.tolist()) == set(range(20)) and set(a.tolist()) == set(range(60))
        cnt = np.bincount(a, minlength=60)
        assert cnt.min() > 0.6 * cnt.mean() and cnt.max() < 1.4 * cnt.mean()


def test_mixed_sampler_uses_demos_only_while_agent_buffer_is_empty():
    cfg = dr.make_config("mixed", demo_fraction=0.25)
    st = dr.init(cfg, _example(), 100, _batch(20, 1))
    batch, smp = dr.sample(cfg, st, jax.random.PRNGKey(0), 32)
    assert float(smp.is_demo.min()) == 1.0 and float(batch.reward.min()) == 1.0


def test_demo_fraction_anneals_linearly():
    cfg = dr.make_config("mixed", demo_fraction=0.5, demo_fraction_end=0.1, anneal_updates=1000)
    f = jax.jit(lambda t: dr.demo_fraction(cfg, t))
    for t, want in [(0, 0.5), (250, 0.4), (500, 0.3), (1000, 0.1), (5000, 0.1)]:
        assert abs(float(f(t)) - want) < 1e-6, t
    st = dr.add_batch(dr.init(cfg, _example(), 100, _batch(20, 1)), _batch(60, 0))
    for t, want in [(0, 32), (500, 19), (2000, 6)]:  # round(0.5 * 64), round(0.3 * 64), round(0.1 * 64)
        _, smp = dr.sample(cfg, st, jax.random.PRNGKey(t), 64, jnp.asarray(t))
        assert int(smp.is_demo.sum()) == want
    # without an end value the fraction stays put
    assert float(dr.demo_fraction(dr.make_config("mixed"), 10 ** 6)) == 0.5


@pytest.mark.parametrize("kw,msg", [
    (dict(mode="ring"), "unknown demo replay mode"),
    (dict(demo_fraction=1.5), "demo_fraction"),
    (dict(demo_fraction_end=0.1), "anneal_updates"),
    (dict(eps=0.0), "eps"),
    (dict(is_normalise="global"), "is_normalise"),
    (dict(pretrain_updates=-1), "pretrain_updates"),
    (dict(mode="prioritized", pretrain_updates=10), "mixed demo replay"),
])
def test_bad_demo_configs_raise(kw, msg):
    with pytest.raises(ValueError, match=msg):
        dr.make_config("mixed", **kw)


def test_demos_must_match_the_example():
    with pytest.raises(ValueError, match="obs"):
        bad = _batch(5, 1)._replace(obs=jnp.zeros((5, OBS + 1)))
        dr.init(dr.make_config("hrse"), _example(), 10, bad)
    with pytest.raises(ValueError, match="no demonstration"):
        dr.init(dr.make_config("hrse"), _example(), 10, _batch(0, 1))


def _with_priorities(cfg, prio, n_demo):
    """A full prioritized buffer of len(prio) slots with the given raw priorities."""
    n = len(prio)
    st = dr.init(cfg, _example(), n - n_demo, _batch(n_demo, 1))
    st = dr.add_batch(st, _batch(n - n_demo, 0))
    return dr.with_priorities(cfg, st, prio)


def test_prioritized_sampling_frequencies_follow_p_to_the_alpha():
    cfg = dr.make_config("hrse")  # alpha 0.3
    prio = np.array([0.2, 0.6, 1.0, 5.0, 30.0, 200.0, 1000.0, 5000.0, 0.6, 2.0, 80.0, 0.25], np.float32)
    st = _with_priorities(cfg, prio, n_demo=4)
    want = prio ** 0.3 / np.sum(prio ** 0.3)
    np.testing.assert_allclose(np.asarray(dr.probabilities(cfg, st)), want, rtol=1e-5)
    draw = jax.jit(lambda k: dr.sample(cfg, st, k, 4096)[1].index)
    idx = np.concatenate([np.asarray(draw(k)) for k in jax.random.split(jax.random.PRNGKey(0), 50)])
    freq = np.bincount(idx, minlength=len(prio)) / len(idx)
    se = np.sqrt(want * (1 - want) / len(idx))
    assert np.all(np.abs(freq - want) < 5 * se), (freq, want)
    # and clearly not proportional to p itself (alpha = 1) or uniform
    assert np.abs(freq - prio / prio.sum()).max() > 0.3
    assert np.abs(freq - 1 / len(prio)).max() > 0.05


def test_prioritized_sampler_never_draws_empty_slots_and_scales():
    cfg = dr.make_config("hrse")
    st = dr.init(cfg, _example(), 100_000, _batch(7, 1))
    st = dr.add_batch(st, _batch(3, 0))  # 10 valid slots out of 100_007
    _, smp = jax.jit(lambda k: dr.sample(cfg, st, k, 20_000))(jax.random.PRNGKey(3))
    assert set(np.asarray(smp.index).tolist()) == set(range(10))


def test_prioritized_sampler_never_draws_empty_slots_when_the_prefix_sums_round_up():
    # Inside a large jitted program XLA summed the CDF's flat tail (the empty slots) so that it crept
    # up by an ulp: a draw landed on an empty slot (P = 0, weight inf, NaN loss at 683k steps of a
    # corridor run with --demo-replay hrse). A prefix sum that grows by 1e-3 per element past the data
    # stands in for that rounding: every draw must still be a slot with weight > 0.
    from jaxnav.replay import prioritized

    def rounding_cumsum(x, axis=None):
        axis = -1 if axis is None else axis
        c = jnp.cumsum(x, axis=axis)
        creep = 1e-3 * jnp.arange(c.shape[axis], dtype=c.dtype)
        return c + (creep if c.ndim == 1 else creep[None, :])

    weights = np.zeros(10_007, np.float32)
    weights[:250] = np.linspace(0.6, 14.0, 250)  # 250 valid slots: 2.5 of the 101 blocks of 100
    draw = jax.jit(lambda k: prioritized._sample_index(k, jnp.asarray(weights), 4096, rounding_cumsum))
    idx = np.concatenate([np.asarray(draw(k)) for k in jax.random.split(jax.random.PRNGKey(0), 8)])
    assert idx.min() >= 0 and idx.max() < 250, idx.max()
    assert np.all(weights[idx] > 0)
    # and with exact prefix sums the draws still follow the weights
    idx = np.asarray(jax.jit(lambda k: prioritized._sample_index(k, jnp.asarray(weights), 200_000))(
        jax.random.PRNGKey(1)))
    freq = np.bincount(idx, minlength=250)[:250] / len(idx)
    want = weights[:250] / weights.sum()
    assert np.abs(freq - want).max() < 5 * np.sqrt(want.max() / len(idx))


def test_importance_weights_on_a_hand_computed_case():
    # p = [1, 4, 9, 16], alpha 0.5: p^alpha = [1, 2, 3, 4], P = [.1, .2, .3, .4], N = 4,
    # (N P)^-1 = [2.5, 1.25, 0.8333, 0.625]; divided by the buffer max 2.5: [1, .5, .3333, .25]
    raw = np.array([2.5, 1.25, 2.5 / 3, 0.625])
    for norm in ("buffer", "batch"):
        cfg = dr.make_config("hrse", alpha=0.5, beta=1.0, is_normalise=norm)
        st = _with_priorities(cfg, [1.0, 4.0, 9.0, 16.0], n_demo=1)
        draw = jax.jit(lambda k: dr.sample(cfg, st, k, 3))
        for k in jax.random.split(jax.random.PRNGKey(0), 20):
            _, smp = draw(k)
            idx, w = np.asarray(smp.index), np.asarray(smp.weight)
            want = raw[idx] / (raw.max() if norm == "buffer" else raw[idx].max())
            np.testing.assert_allclose(w, want, rtol=1e-5)
            np.testing.assert_array_equal(np.asarray(smp.is_demo), (idx < 1).astype(np.float32))
    # beta = 0 switches the correction off
    cfg = dr.make_config("hrse", alpha=0.5, beta=0.0)
    _, smp = dr.sample(cfg, _with_priorities(cfg, [1.0, 4.0, 9.0, 16.0], 1), jax.random.PRNGKey(1), 16)
    np.testing.assert_allclose(np.asarray(smp.weight), 1.0)


def test_priority_update_uses_the_study_formula_and_new_entries_get_the_max():
    cfg = dr.make_config("hrse")
    st = _with_priorities(cfg, [1.0] * 6, n_demo=2)
    smp = dr.Sampled(jnp.array([0, 3, 5], jnp.int32), jnp.array([1.0, 0.0, 0.0]), jnp.ones(3))
    td, q = jnp.array([2.0, -1.0, 0.0]), jnp.array([1.0, 3.0, -10.0])
    st = jax.jit(lambda s: dr.update_priorities(cfg, s, smp, td, q))(st)
    # (Q - y)^2 + 0.2 Q(s, pi(s))^2 + 0.2 (+ 0.4 for a demonstration)
    want = [4 + 0.2 + 0.2 + 0.4, 1.0, 1.0, 1 + 1.8 + 0.2, 1.0, 0 + 20 + 0.2]
    np.testing.assert_allclose(np.asarray(st.priority), want, rtol=1e-6)
    assert abs(float(st.max_priority) - 20.2) < 1e-5
    np.testing.assert_allclose(np.asarray(st.powered), np.asarray(want) ** 0.3, rtol=1e-5)
    st = dr.add_batch(st, _batch(1, 0))  # overwrites the oldest agent slot (2)
    assert abs(float(st.priority[2]) - 20.2) < 1e-5
    np.testing.assert_allclose(np.asarray(st.priority[:2]), want[:2], rtol=1e-6)  # demos untouched
    assert abs(float(st.powered[2]) - 20.2 ** 0.3) < 1e-5


# ---------------------------------------------------------------------------
# Agents

def _small(m, **kw):
    base = dict(actor_hidden=(32, 32), critic_hidden=(32, 32), batch_size=64, layer_norm=False,
                normalize_obs=False, reward_scale=1.0, max_grad_norm=None, learning_starts=64)
    return m.make_config("parallel", **{**base, **kw})


def _rand_batch(key, n=64, obs=4):
    k1, k2, k3 = jax.random.split(key, 3)
    o = jax.random.normal(k1, (n, obs))
    a = jax.random.uniform(k2, (n, 2), minval=-1, maxval=1)
    return Transition(o, a, jax.random.normal(k3, (n,)), o * 0.9, jnp.zeros(n), jnp.zeros(n))


MODULES = {"ddpg": ddpg, "td3": td3}
OBS4, ACT2 = spaces.Box(-np.inf, np.inf, (4,)), spaces.Box(-1.0, 1.0, (2,))
_JIT = {}


def _update(m, cfg, st, b, k, **kw):
    """m.update under jit (eager op-by-op dispatch is slow on a shared CPU)."""
    f = _JIT.setdefault(m.__name__, jax.jit(m.update, static_argnums=0, static_argnames="per_sample"))
    return f(cfg, st, b, k, **kw)


@pytest.mark.parametrize("name", ["ddpg", "td3"])
def test_agent_defaults_unchanged_and_unit_weights_are_a_no_op(name):
    m = MODULES[name]
    cfg = _small(m)
    st = m.init(cfg, jax.random.PRNGKey(0), OBS4, ACT2, 8)
    b = _rand_batch(jax.random.PRNGKey(1))
    k = jax.random.PRNGKey(2)
    s0, i0 = _update(m, cfg, st, b, k)
    s1, i1 = _update(m, cfg, st, b, k, weights=jnp.ones(64), demo_mask=jnp.ones(64))
    assert set(i0) == {"critic_loss", "actor_loss", "q_mean", "actor_updated"}  # bc_weight 0
    assert set(i1) == set(i0)
    for x, y in zip(jax.tree.leaves(s0), jax.tree.leaves(s1)):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("name", ["ddpg", "td3"])
def test_weighted_critic_loss_and_per_sample_outputs(name):
    m = MODULES[name]
    cfg = _small(m)
    st = m.init(cfg, jax.random.PRNGKey(0), OBS4, ACT2, 8)
    b = _rand_batch(jax.random.PRNGKey(1))
    k = jax.random.PRNGKey(2)
    w = jax.random.uniform(jax.random.PRNGKey(3), (64,))
    new, info = _update(m, cfg, st, b, k, weights=w, per_sample=True)
    actor, critic = ddpg.networks(cfg, 4, 2)
    y = jax.jit(m.td_target, static_argnums=0)(cfg, st, b, k)
    if name == "ddpg":
        q = critic.apply(st.critic, b.obs, b.action)
        loss = jnp.mean(w * (q - y) ** 2)
        c1 = new.critic
    else:
        q2 = jax.vmap(critic.apply, in_axes=(0, None, None))(st.critic, b.obs, b.action)
        loss = jnp.sum(jnp.mean(w[None] * (q2 - y[None]) ** 2, axis=1))
        q = q2[0]
        c1 = jax.tree.map(lambda x: x[0], new.critic)
    np.testing.assert_allclose(float(info["critic_loss"]), float(loss), rtol=1e-5)
    np.testing.assert_allclose(np.asarray(info["td_error"]), np.asarray(q - y), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(np.asarray(info["q_sa"]), np.asarray(q), rtol=1e-5, atol=1e-5)
    q_pi = critic.apply(c1, b.obs, actor.apply(st.actor, b.obs))  # updated critic, pre-update actor
    np.testing.assert_allclose(np.asarray(info["q_pi"]), np.asarray(q_pi), rtol=1e-5, atol=1e-5)
    # zero weight on half the batch: that half does not move the critic
    w2 = (jnp.arange(64) < 32).astype(jnp.float32)
    b2 = b._replace(reward=b.reward.at[32:].add(1000.0))
    n_a, _ = _update(m, cfg, st, b, k, weights=w2)
    n_b, _ = _update(m, cfg, st, b2, k, weights=w2)
    for x, z in zip(jax.tree.leaves(n_a.critic), jax.tree.leaves(n_b.critic)):
        np.testing.assert_allclose(np.asarray(x), np.asarray(z), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("name", ["ddpg", "td3"])
def test_q_filtered_behaviour_cloning(name):
    m = MODULES[name]
    cfg = _small(m, bc_weight=1.0, policy_delay=1) if name == "td3" else _small(m, bc_weight=1.0)
    st = m.init(cfg, jax.random.PRNGKey(0), OBS4, ACT2, 8)
    b = _rand_batch(jax.random.PRNGKey(1))
    k = jax.random.PRNGKey(2)
    actor, critic = ddpg.networks(cfg, 4, 2)
    mask = (jnp.arange(64) % 2).astype(jnp.float32)
    new, info = _update(m, cfg, st, b, k, demo_mask=mask)
    c1 = new.critic if name == "ddpg" else jax.tree.map(lambda x: x[0], new.critic)
    pi = actor.apply(st.actor, b.obs)
    passed = mask * (critic.apply(c1, b.obs, b.action) > critic.apply(c1, b.obs, pi))
    want_bc = jnp.sum(passed * jnp.sum((pi - b.action) ** 2, -1)) / jnp.sum(mask)
    np.testing.assert_allclose(float(info["bc_loss"]), float(want_bc), rtol=1e-5)
    np.testing.assert_allclose(float(info["bc_filter_pass"]), float(passed.sum() / mask.sum()), rtol=1e-6)
    # no demos in the batch: the same step as without behaviour cloning
    plain, _ = _update(m, dataclasses.replace(cfg, bc_weight=0.0), st, b, k)
    none, info0 = _update(m, cfg, st, b, k, demo_mask=jnp.zeros(64))
    assert float(info0["bc_loss"]) == 0.0
    for x, z in zip(jax.tree.leaves(plain.actor), jax.tree.leaves(none.actor)):
        np.testing.assert_allclose(np.asarray(x), np.asarray(z), rtol=1e-6, atol=1e-7)


def test_unfiltered_behaviour_cloning_imitates_the_demonstrator():
    cfg = _small(ddpg, bc_weight=100.0, bc_q_filter=False, actor_lr=1e-3)
    st = ddpg.init(cfg, jax.random.PRNGKey(0), OBS4, ACT2, 8)

    def expert(o):
        return jnp.tanh(o[:, 2:] - o[:, :2])

    @jax.jit
    def run(st, key):
        def body(st, k):
            k1, k2 = jax.random.split(k)
            b = _rand_batch(k1)
            b = b._replace(action=expert(b.obs))
            return ddpg.update(cfg, st, b, k2, demo_mask=jnp.ones(64))
        return jax.lax.scan(body, st, jax.random.split(key, 600))

    o = jax.random.normal(jax.random.PRNGKey(9), (256, 4))
    err0 = float(jnp.mean((ddpg.policy(cfg, st, o) - expert(o)) ** 2))
    st, _ = run(st, jax.random.PRNGKey(1))
    err = float(jnp.mean((ddpg.policy(cfg, st, o) - expert(o)) ** 2))
    assert err < 0.1 * err0, (err0, err)


def test_negative_bc_weight_rejected():
    with pytest.raises(ValueError, match="bc_weight"):
        ddpg.make_config("parallel", bc_weight=-1.0)


# ---------------------------------------------------------------------------
# One jitted trainer update, and the trainer itself

@pytest.mark.parametrize("preset", ["mixed", "hrse"])
def test_update_step_runs_under_jit_and_sets_priorities(preset):
    cfg = dr.make_config(preset)
    acfg = _small(ddpg, bc_weight=0.5 if preset == "mixed" else 0.0)
    ex = Transition(jnp.zeros(4), jnp.zeros(2), jnp.zeros(()), jnp.zeros(4), jnp.zeros(()), jnp.zeros(()))
    demos = _rand_batch(jax.random.PRNGKey(5), n=100)
    st = dr.add_batch(dr.init(cfg, ex, 500, demos), _rand_batch(jax.random.PRNGKey(6), n=200))
    agent = ddpg.init(acfg, jax.random.PRNGKey(0), OBS4, ACT2, 8)
    rp = dr.make(cfg, 500, acfg.batch_size, demos)

    @jax.jit
    def run(agent, st, key):
        def body(c, k):
            a, s, u = c
            a, s, info = update_step(ddpg, acfg, rp, a, s, u, k)
            return (a, s, u + 1), info
        return jax.lax.scan(body, (agent, st, jnp.zeros((), jnp.int32)), jax.random.split(key, 20))

    (agent2, st2, _), info = run(agent, st, jax.random.PRNGKey(1))
    assert int(agent2.updates) == 20
    assert all(np.all(np.isfinite(np.asarray(v))) for v in info.values())
    assert "td_error" not in info and "q_sa" not in info and "demo_frac" in info
    if preset == "mixed":
        np.testing.assert_allclose(np.asarray(info["demo_frac"]), 0.5)
        assert "bc_loss" in info
    else:
        changed = np.asarray(st2.priority != st.priority)
        assert changed.sum() > 100  # 20 batches of 64 touched many slots
        assert float(st2.priority[:300].min()) >= 0.2  # eps floor on every valid slot
        assert 0.0 < float(np.mean(info["demo_frac"])) < 1.0
    for x, y in zip(jax.tree.leaves(_demo_slots(st2)), jax.tree.leaves(_demo_slots(st))):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def _point_demos(n_episodes=40, T=12):
    """Scripted point-env demonstrations: straight to the goal at full speed."""
    from helpers import PointEnv
    env = PointEnv()
    obs, act, rew, nxt, term = [], [], [], [], []
    for i in range(n_episodes):
        s = env.reset(jax.random.PRNGKey(100 + i))
        for _ in range(T):
            d = s.obs[2:]
            a = jnp.clip(d / 0.1, -1, 1)
            ns = env.step(s, a)
            obs.append(s.obs); act.append(a); rew.append(ns.reward); nxt.append(ns.obs)
            term.append(ns.done)
            if float(ns.done) > 0:
                break
            s = ns
    f = lambda x: np.asarray(jnp.stack(x), np.float32)
    return Transition(f(obs), f(act), f(rew), f(nxt), f(term), np.zeros(len(rew), np.float32))


@pytest.mark.parametrize("preset", ["hrse", "mixed"])
def test_trainer_runs_with_demonstrations(preset, tmp_path):
    from jaxnav import trainer as train
    from helpers import PointEnv, wrap
    demos = _point_demos()
    tcfg = train.TrainConfig(algo="ddpg", preset="parallel", num_envs=16, total_steps=16 * 40,
                             episode_length=30, chunk_steps=20, seed=1)
    acfg = agents.make_config("ddpg", "parallel", actor_hidden=(32, 32), critic_hidden=(32, 32),
                              batch_size=64, buffer_size=2000, learning_starts=64,
                              bc_weight=0.1 if preset == "mixed" else 0.0)
    res = train.train(PointEnv(), tcfg, acfg, out_dir=str(tmp_path), wrap_fn=wrap, progress=False,
                      tensorboard=False, demos=demos, demo_cfg=dr.make_config(preset))
    buf = res.carry.replay
    assert int(buf.size) == len(demos.reward) + 16 * 40
    # demos in the buffer: updates from the first vector step on
    assert int(res.carry.agent.updates) == 40 * acfg.updates_per_step
    np.testing.assert_array_equal(np.asarray(_demo_slots(buf).obs), demos.obs)
    rows = res.history
    assert all(np.isfinite(r["q_mean"]) for r in rows)
    fr = [r["demo_frac"] for r in rows]
    if preset == "mixed":
        assert all(abs(f - 0.5) < 1e-6 for f in fr[1:])
    else:
        assert all(0.0 < f < 1.0 for f in fr)
    # resume needs the same demonstrations
    with pytest.raises(ValueError, match="demonstrations"):
        train.train(PointEnv(), tcfg, acfg, resume=str(tmp_path), wrap_fn=wrap, progress=False,
                    tensorboard=False)


def _point_loop(pretrain_updates, bc_weight=10.0):
    from jaxnav import trainer as train
    from helpers import PointEnv, wrap
    tcfg = train.TrainConfig(algo="ddpg", preset="parallel", num_envs=16, total_steps=16 * 40,
                             episode_length=30, chunk_steps=10, seed=1, checkpoint_every=1)
    acfg = agents.make_config("ddpg", "parallel", actor_hidden=(32, 32), critic_hidden=(32, 32),
                              batch_size=64, buffer_size=2000, learning_starts=64, actor_lr=1e-3,
                              bc_weight=bc_weight, bc_q_filter=False)
    cfg = dr.make_config("nair", pretrain_updates=pretrain_updates)
    return PointEnv(), tcfg, acfg, cfg, wrap


def test_pretraining_on_the_demonstrations_alone_imitates_them_and_leaves_the_run_as_it_was():
    from jaxnav.trainer.loop import init, make_loop, pretrain
    demos = _point_demos()
    env, tcfg, acfg, cfg, wrap = _point_loop(300)
    loop = make_loop(env, tcfg, acfg, demos, cfg, wrap)
    c0 = init(loop, 1)
    c1, info = pretrain(loop, c0, 300)
    np.testing.assert_allclose(np.asarray(info["demo_frac"]), 1.0)   # the agent's buffer is still empty
    assert np.asarray(info["critic_loss"]).shape == (300,) and np.all(np.isfinite(np.asarray(info["critic_loss"])))
    err = lambda c: float(jnp.mean((ddpg.policy(acfg, c.agent, jnp.asarray(demos.obs)) - demos.action) ** 2))
    assert err(c1) < 0.3 * err(c0), (err(c0), err(c1))
    # nothing but the agent moved: no env step, no transition stored, the run's key and update clock unchanged
    for name in ("replay", "env_state", "key", "vsteps", "updates"):
        for x, y in zip(jax.tree.leaves(getattr(c1, name)), jax.tree.leaves(getattr(c0, name))):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=name)
    again, _ = pretrain(loop, c0, 300)   # a seed fixes it
    for x, y in zip(jax.tree.leaves(again.agent), jax.tree.leaves(c1.agent)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    # run_seeds pretrains its stacked seeds in one vmapped call: the same updates as seed by seed
    c2 = init(loop, 2)
    stacked = jax.tree.map(lambda *x: jnp.stack(x), c0, c2)
    both, info2 = pretrain(loop, stacked, 300, batched=True)
    assert np.asarray(info2["critic_loss"]).shape == (2, 300)
    for i, one in enumerate((c1, pretrain(loop, c2, 300)[0])):
        for x, y in zip(jax.tree.leaves(both.agent), jax.tree.leaves(one.agent)):
            np.testing.assert_allclose(np.asarray(x)[i], np.asarray(y), rtol=1e-4, atol=1e-5)


def test_a_pretrained_run_resumes_exactly_without_pretraining_again(tmp_path):
    from jaxnav import trainer as train
    demos = _point_demos()
    env, tcfg, acfg, cfg, wrap = _point_loop(200)
    kw = dict(wrap_fn=wrap, progress=False, tensorboard=False, demos=demos)
    whole = train.train(env, tcfg, acfg, out_dir=str(tmp_path / "whole"), demo_cfg=cfg, **kw)
    train.train(env, tcfg, acfg, out_dir=str(tmp_path / "part"), demo_cfg=cfg, stop_after_chunks=2, **kw)
    resumed = train.train(env, None, resume=str(tmp_path / "part"), **kw)
    for x, y in zip(jax.tree.leaves(resumed.carry.agent), jax.tree.leaves(whole.carry.agent)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    plain = train.train(env, tcfg, acfg, out_dir=str(tmp_path / "plain"), demo_cfg=dr.make_config("nair"), **kw)
    assert not np.array_equal(np.asarray(jax.tree.leaves(plain.carry.agent)[0]),
                              np.asarray(jax.tree.leaves(whole.carry.agent)[0]))
    assert train.read_meta(str(tmp_path / "whole" / "checkpoint.npz"))["demo_config"]["pretrain_updates"] == 200


def _human_mat():
    from conftest import HUMAN_MAT, require
    return str(require(HUMAN_MAT))


def test_corridor_cli_trains_with_the_human_data(tmp_path):
    """`python -m experiments.corridor --demos <the study's .mat>`: a tiny run
    with the study's prioritized buffer on the real corridor."""
    import json
    from experiments import corridor
    out = tmp_path / "run"
    s = corridor.main(["--algo", "ddpg", "--preset", "hrse", "--num-envs", "2", "--steps", "100",
                       "--chunk-steps", "50", "--eval-missions", "1", "--eval-steps", "10",
                       "--demos", _human_mat(), "--demo-replay", "hrse", "--out", str(out),
                       "--no-progress"])
    assert s["demos"]["transitions"] == 1040
    assert s["demos"]["demo_replay"]["mode"] == "prioritized"
    assert s["updates"] > 0  # 1040 demos >= learning_starts 512: updates from the start
    assert json.loads((out / "demos.json").read_text())["transitions"] == 1040
    import csv
    rows = list(csv.DictReader(open(out / "metrics.csv")))
    assert all(0.0 < float(r["demo_frac"]) <= 1.0 for r in rows)


@pytest.mark.slow
def test_compare_cli_smoke(tmp_path):
    import json
    from experiments import corridor
    s = corridor.main(["--compare", "--steps", "400", "--chunk-steps", "25", "--num-envs", "2",
                       "--seeds", "0", "1", "--demos", _human_mat(), "--out", str(tmp_path)])
    assert (tmp_path / "compare.png").read_bytes()[:4] == b"\x89PNG"
    js = json.loads((tmp_path / "compare.json").read_text())
    assert len(js["steps_to_reward"]["per_seed"]) == 2 and js["env_steps_per_run"] == 400
    assert s["demos"]["transitions"] == 1040
