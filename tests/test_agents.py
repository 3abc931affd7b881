"""DDPG / TD3 pure functions: presets, targets, delays, exploration, learning, spaces.

The tiny stand-in env and its batched wrapper (used by the trainer tests) live in tests/helpers.py.
"""
import dataclasses

import numpy as np
import jax
import jax.numpy as jnp
import pytest

from jaxnav import agents, spaces
from jaxnav.agents import ddpg, explore, td3
from jaxnav.replay import Transition


# ---------------------------------------------------------------------------

MODULES = {"ddpg": ddpg, "td3": td3}
OBS4, ACT2 = spaces.Box(-np.inf, np.inf, (4,)), spaces.Box(-1.0, 1.0, (2,))
NAV_ACTIONS = spaces.Box(-1.0, 1.0, (2,), one_sided=(1,))   # the navigation task's: a[1] is forward speed


def test_hrse_presets_follow_the_study():
    for m in (ddpg, td3):
        c = m.make_config("hrse")
        assert c.actor_hidden == (500, 500, 500) and c.critic_branch == 500 and c.critic_hidden == (500, 500)
        assert (c.actor_lr, c.critic_lr, c.gamma, c.tau, c.batch_size) == (1e-4, 1e-4, 0.9, 0.01, 512)
        assert (c.update_every, c.learning_starts, c.buffer_size) == (5, 512, 1_000_000)
        assert c.noise == "epsilon" and c.eps_start == 0.9 and c.eps_decay == 0.99995
        k = m.make_config("keras_rl")
        assert (k.noise, k.ou_theta, k.ou_sigma, k.ou_dt, k.learning_starts) == ("ou", 0.15, 0.3, 0.01, 5000)
        p = m.make_config("parallel")
        assert p.noise == "gaussian" and p.sigma_min < p.sigma_max
    p = td3.make_config("parallel")
    assert p.policy_delay == 2 and p.target_noise == 0.2 and p.target_noise_clip == 0.5


@pytest.mark.parametrize("algo,preset,kw,msg", [
    ("td3", "nope", {}, "unknown TD3 preset"),
    ("ddpg", "nope", {}, "unknown DDPG preset"),
    ("sac", "hrse", {}, "unknown algorithm"),
    ("ddpg", "hrse", {"actor_lr": -1e-3}, "actor_lr"),
    ("td3", "parallel", {"batch_size": 10_000, "buffer_size": 5_000}, "exceeds buffer_size"),
    ("td3", "parallel", {"noise": "pink"}, "unknown noise"),
    ("td3", "parallel", {"policy_delay": 0}, "policy_delay"),
])
def test_bad_configs_raise_value_error(algo, preset, kw, msg):
    with pytest.raises(ValueError, match=msg):
        agents.make_config(algo, preset, **kw)


def _small(m, **kw):
    base = dict(actor_hidden=(32, 32), critic_hidden=(32, 32), batch_size=64, buffer_size=1000,
                learning_starts=64)
    return m.make_config("parallel", **{**base, **kw})


def _batch(key, n=64, obs=4, act=2, terminated=0.0, truncated=0.0):
    k = jax.random.split(key, 4)
    return Transition(jax.random.normal(k[0], (n, obs)), jax.random.uniform(k[1], (n, act), minval=-1, maxval=1),
                      jax.random.normal(k[2], (n,)), jax.random.normal(k[3], (n, obs)),
                      jnp.full((n,), terminated), jnp.full((n,), truncated))


@pytest.mark.parametrize("name", ["ddpg", "td3"])
def test_targets_bootstrap_through_truncation_not_termination(name):
    m = MODULES[name]
    cfg = _small(m, normalize_obs=False, reward_scale=1.0, gamma=0.9)
    st = m.init(cfg, jax.random.PRNGKey(0), OBS4, ACT2, 8)
    # give the target critic a clearly non-zero output
    st = st._replace(target_critic=jax.tree.map(lambda x: x + 0.3, st.target_critic))
    key = jax.random.PRNGKey(1)
    term = _batch(key, terminated=1.0)
    trunc = _batch(key, truncated=1.0)
    y_term = m.td_target(cfg, st, term, key)
    y_trunc = m.td_target(cfg, st, trunc, key)
    np.testing.assert_allclose(np.asarray(y_term), np.asarray(term.reward), rtol=1e-6)
    boot = np.asarray(y_trunc - trunc.reward) / 0.9
    assert np.min(np.abs(boot)) > 1e-3  # truncated transitions do bootstrap


def test_td3_target_is_min_of_the_two_critics():
    cfg = _small(td3, normalize_obs=False, reward_scale=1.0, target_noise=0.0, gamma=0.5)
    st = td3.init(cfg, jax.random.PRNGKey(0), OBS4, ACT2, 8)
    b = _batch(jax.random.PRNGKey(2))
    actor, critic = ddpg.networks(cfg, 4, 2)
    a2 = actor.apply(st.target_actor, b.next_obs)
    q = [critic.apply(jax.tree.map(lambda x: x[i], st.target_critic), b.next_obs, a2) for i in (0, 1)]
    assert not np.allclose(np.asarray(q[0]), np.asarray(q[1]))  # two independent critics
    want = b.reward + 0.5 * jnp.minimum(q[0], q[1])
    np.testing.assert_allclose(np.asarray(td3.td_target(cfg, st, b, jax.random.PRNGKey(3))),
                               np.asarray(want), rtol=1e-5, atol=1e-6)


def _changed(a, b):
    return any(not np.array_equal(np.asarray(x), np.asarray(y)) for x, y in
               zip(jax.tree.leaves(a), jax.tree.leaves(b)))


def test_td3_policy_delay_moves_actor_and_targets_every_second_update():
    cfg = _small(td3, policy_delay=2)
    st0 = td3.init(cfg, jax.random.PRNGKey(0), OBS4, ACT2, 8)
    upd = jax.jit(td3.update, static_argnums=0)
    st1, i1 = upd(cfg, st0, _batch(jax.random.PRNGKey(1)), jax.random.PRNGKey(2))
    assert _changed(st0.critic, st1.critic)
    assert not _changed(st0.actor, st1.actor) and not _changed(st0.target_critic, st1.target_critic)
    assert float(i1["actor_updated"]) == 0.0
    st2, i2 = upd(cfg, st1, _batch(jax.random.PRNGKey(3)), jax.random.PRNGKey(4))
    assert _changed(st1.actor, st2.actor) and _changed(st1.target_critic, st2.target_critic)
    assert _changed(st1.target_actor, st2.target_actor)
    assert float(i2["actor_updated"]) == 1.0 and int(st2.updates) == 2


def test_ddpg_targets_follow_polyak():
    cfg = _small(ddpg, tau=0.25)
    st0 = ddpg.init(cfg, jax.random.PRNGKey(0), OBS4, ACT2, 8)
    st1, _ = jax.jit(ddpg.update, static_argnums=0)(cfg, st0, _batch(jax.random.PRNGKey(1)), jax.random.PRNGKey(2))
    for t0, o1, t1 in zip(jax.tree.leaves(st0.target_actor), jax.tree.leaves(st1.actor),
                          jax.tree.leaves(st1.target_actor)):
        np.testing.assert_allclose(np.asarray(t1), np.asarray(0.25 * o1 + 0.75 * t0), rtol=1e-5, atol=1e-7)


def test_gaussian_sigma_redrawn_only_at_episode_start_and_within_range():
    cfg = _small(td3, sigma_min=0.1, sigma_max=0.4)
    es = explore.init(cfg, jax.random.PRNGKey(0), 256, ACT2)
    assert float(es.sigma.min()) >= 0.1 and float(es.sigma.max()) <= 0.4
    assert float(jnp.std(es.sigma)) > 0.05  # genuinely mixed across envs
    new = jnp.arange(256) % 2 == 0
    a, es2 = explore.explore(cfg, es, jnp.zeros((256, 2)), jax.random.PRNGKey(1), new)
    changed = np.asarray(es2.sigma != es.sigma)
    assert changed[0::2].mean() > 0.95 and not changed[1::2].any()
    assert float(jnp.max(jnp.abs(a))) <= 1.0
    # noise scale follows each env's sigma: large-sigma envs move further
    big, _ = explore.explore(cfg, es, jnp.zeros((256, 2)), jax.random.PRNGKey(2), jnp.zeros(256, bool))
    s = np.asarray(es.sigma)
    mag = np.abs(np.asarray(big)).mean(1)
    assert mag[s > 0.3].mean() > 1.5 * mag[s < 0.2].mean()


def test_correlated_gaussian_noise_is_ar1_with_the_envs_sigma():
    cfg = _small(td3, sigma_min=0.2, sigma_max=0.2, noise_rho=0.9)
    n = 2048
    es = explore.init(cfg, jax.random.PRNGKey(0), n, ACT2)
    zero = jnp.zeros((n, 2))
    xs = []
    new = jnp.ones(n, bool)
    for t in range(40):
        a, es = explore.explore(cfg, es, zero, jax.random.PRNGKey(t + 1), new)
        new = jnp.zeros(n, bool)
        xs.append(np.asarray(es.ou))
    x = np.stack(xs)  # [T, N, 2] unit-variance AR(1) states
    assert abs(x.std() - 1.0) < 0.05                       # stationary from the first step
    lag1 = np.mean(x[1:] * x[:-1]) / np.mean(x * x)
    assert abs(lag1 - 0.9) < 0.03, lag1
    np.testing.assert_allclose(np.asarray(a), np.clip(0.2 * x[-1], -1, 1), atol=1e-6)  # scaled by sigma
    # a new episode restarts the process: no correlation with the previous state
    _, es2 = explore.explore(cfg, es, zero, jax.random.PRNGKey(99), jnp.ones(n, bool))
    assert abs(np.mean(np.asarray(es2.ou) * x[-1])) < 0.1
    # rho = 0 is the white noise of before, draw for draw
    white = _small(td3, sigma_min=0.2, sigma_max=0.2)
    es0 = explore.init(white, jax.random.PRNGKey(0), n, ACT2)
    a0, _ = explore.explore(white, es0, zero, jax.random.PRNGKey(5), jnp.zeros(n, bool))
    want = np.clip(0.2 * np.asarray(jax.random.normal(jax.random.split(jax.random.PRNGKey(5), 3)[0], (n, 2))), -1, 1)
    np.testing.assert_allclose(np.asarray(a0), want, atol=1e-6)
    with pytest.raises(ValueError, match="noise_rho"):
        _small(td3, noise_rho=1.0)


def test_gaussian_noise_scale_scales_each_dimension():
    n = 4096
    cfg = _small(td3, sigma_min=0.2, sigma_max=0.2, noise_scale=(1.0, 0.25))
    es = explore.init(cfg, jax.random.PRNGKey(0), n, ACT2)
    a, _ = explore.explore(cfg, es, jnp.zeros((n, 2)), jax.random.PRNGKey(1), jnp.zeros(n, bool))
    std = np.asarray(a).std(0)
    assert abs(std[0] - 0.2) < 0.01 and abs(std[1] - 0.05) < 0.003, std
    # the same draws as without the scale, dimension by dimension
    plain = _small(td3, sigma_min=0.2, sigma_max=0.2)
    a1, _ = explore.explore(plain, explore.init(plain, jax.random.PRNGKey(0), n, ACT2), jnp.zeros((n, 2)),
                            jax.random.PRNGKey(1), jnp.zeros(n, bool))
    np.testing.assert_allclose(np.asarray(a), np.clip(np.asarray(a1) * [1.0, 0.25], -1, 1), atol=1e-6)
    with pytest.raises(ValueError, match="noise_scale"):
        _small(td3, noise_scale=(1.0, -0.1))
    with pytest.raises(ValueError, match="noise_scale has 3 values"):
        explore.explore(_small(td3, noise_scale=(1.0, 1.0, 1.0)), es, jnp.zeros((n, 2)), jax.random.PRNGKey(1),
                        jnp.zeros(n, bool))


def test_ou_noise_is_correlated_and_resets():
    cfg = ddpg.make_config("keras_rl")
    es = explore.init(cfg, jax.random.PRNGKey(0), 64, ACT2)
    xs, no_reset = [], jnp.zeros(64, bool)
    for i in range(50):
        _, es = explore.explore(cfg, es, jnp.zeros((64, 2)), jax.random.PRNGKey(i), no_reset)
        xs.append(np.asarray(es.ou))
    xs = np.stack(xs)
    lag1 = np.corrcoef(xs[1:].ravel(), xs[:-1].ravel())[0, 1]
    assert lag1 > 0.9  # theta*dt = 0.0015: a slowly wandering process
    _, es_r = explore.explore(cfg, es, jnp.zeros((64, 2)), jax.random.PRNGKey(99), jnp.ones(64, bool))
    # after a reset the state is one fresh increment, sigma*sqrt(dt) = 0.03 scale
    assert float(jnp.std(es_r.ou)) < 0.06 < float(np.std(xs[-1]))


def test_epsilon_noise_decays_per_transition_and_pushes_linear_forward():
    cfg = ddpg.make_config("hrse")
    es = explore.init(cfg, jax.random.PRNGKey(0), 1000, NAV_ACTIONS)
    a, es2 = explore.explore(cfg, es, jnp.zeros((1000, 2)), jax.random.PRNGKey(1), jnp.zeros(1000, bool))
    np.testing.assert_allclose(float(es2.eps), 0.9 * 0.99995 ** 1000, rtol=1e-5)
    a = np.asarray(a)
    perturbed = np.any(a != 0, axis=1)
    assert 0.85 < perturbed.mean() < 0.95  # eps = 0.9
    assert a[:, 1].min() >= 0 and a[:, 1].max() <= 0.8  # u * 0.4 in sigmoid units
    assert np.abs(a[:, 0]).max() <= 0.2  # (u - 0.5) * 0.4


@pytest.mark.parametrize("name,extra", [("ddpg", {}), ("td3", {}),
                                        ("td3", dict(num_atoms=51, v_min=-10.0, v_max=1.0))],  # C51 critics
                         ids=["ddpg", "td3", "td3-c51"])
def test_actor_critic_solves_a_contextual_bandit(name, extra):
    """One-step task, reward -(a - target(s))^2: the critic must learn Q and the
    actor must follow its gradient to the best action."""
    m = MODULES[name]
    cfg = _small(m, batch_size=128, actor_lr=1e-3, critic_lr=1e-3, layer_norm=False,
                 normalize_obs=False, reward_scale=1.0, max_grad_norm=None, **extra)
    st = m.init(cfg, jax.random.PRNGKey(0), OBS4, ACT2, 8)

    def best(obs):
        return jnp.tanh(obs[:, :2])

    @jax.jit
    def train(st, key):
        def body(st, k):
            k1, k2, k3 = jax.random.split(k, 3)
            obs = jax.random.normal(k1, (128, 4))
            act = jax.random.uniform(k2, (128, 2), minval=-1, maxval=1)
            r = -jnp.sum((act - best(obs)) ** 2, axis=1)
            b = Transition(obs, act, r, obs, jnp.ones(128), jnp.zeros(128))
            return m.update(cfg, st, b, k3)
        return jax.lax.scan(body, st, jax.random.split(key, 1500))

    test_obs = jax.random.normal(jax.random.PRNGKey(9), (256, 4))
    err0 = float(jnp.mean(jnp.sum((m.policy(cfg, st, test_obs) - best(test_obs)) ** 2, 1)))
    st, info = train(st, jax.random.PRNGKey(1))
    err = float(jnp.mean(jnp.sum((m.policy(cfg, st, test_obs) - best(test_obs)) ** 2, 1)))
    assert err < 0.1 * err0 and err < 0.05, (err0, err)
    assert float(info["critic_loss"][-100:].mean()) < float(info["critic_loss"][:100].mean())


def test_epsilon_noise_is_two_sided_where_the_action_space_says_nothing():
    cfg = ddpg.make_config("hrse")
    es = explore.init(cfg, jax.random.PRNGKey(0), 1000, ACT2)
    a, _ = explore.explore(cfg, es, jnp.zeros((1000, 2)), jax.random.PRNGKey(1), jnp.zeros(1000, bool))
    a = np.asarray(a)
    assert a[:, 1].min() < -0.1 and np.abs(a).max() <= 0.2  # (u - 0.5) * 0.4 on both dimensions


DISCRETE = spaces.Discrete(3)


def _spaces_for(module):
    return (OBS4, ACT2) if module.ACTION_SPACE is spaces.Box else (OBS4, DISCRETE)


@pytest.mark.parametrize("name", agents.list_agents())
def test_every_registered_agent_follows_the_protocol(name):
    """Conformance: each agent's functions, on the spaces it accepts, with the shapes the trainer relies on."""
    m = agents.get(name)
    obs_space, action_space = _spaces_for(m)
    cfg = m.make_config(sorted(m.PRESETS)[0])
    m.check_spaces(obs_space, action_space)
    st = m.init(cfg, jax.random.PRNGKey(0), obs_space, action_space, 8)
    obs = jax.random.normal(jax.random.PRNGKey(1), (8, 4))
    a = m.policy(cfg, st, obs)
    assert a.shape == (8,) + action_space.shape and bool(action_space.contains(a))
    a2, st = m.act(cfg, m.observe(cfg, st, obs), obs, jax.random.PRNGKey(2), jnp.ones(8, bool))
    assert a2.shape == a.shape and a2.dtype == a.dtype and bool(action_space.contains(a2))
    w = m.warmup_action(cfg, jax.random.PRNGKey(3), action_space, 8)
    assert w.shape == a.shape and w.dtype == jnp.dtype(action_space.dtype) and bool(action_space.contains(w))
    k = jax.random.split(jax.random.PRNGKey(4), 3)
    batch = Transition(jax.random.normal(k[0], (16, 4)), action_space.sample(k[1], (16,)),
                       jax.random.normal(k[2], (16,)), jax.random.normal(k[0], (16, 4)), jnp.zeros(16), jnp.zeros(16))
    st2, info = jax.jit(m.update, static_argnums=0, static_argnames="per_sample")(
        cfg, st, batch, jax.random.PRNGKey(5), weights=jnp.ones(16), demo_mask=jnp.zeros(16), per_sample=True)
    for key in ("td_error", "q_sa", "q_pi"):
        assert info[key].shape == (16,), key
    scalars = {k: v for k, v in info.items() if k not in ("td_error", "q_sa", "q_pi")}
    assert "q_mean" in scalars and set(m.INFO_KEYS) & set(scalars)
    assert all(np.shape(v) == () and np.isfinite(float(v)) for v in scalars.values())
    assert set(m.INFO_WEIGHTS.values()) <= set(scalars) | {"actor_updated"}
    assert all(np.shape(v) == () for v in m.metrics(st2).values())
    assert jax.tree.structure(st2) == jax.tree.structure(st)


@pytest.mark.parametrize("name", agents.list_agents())
def test_agents_reject_the_other_kind_of_action_space_naming_both(name):
    m = agents.get(name)
    other = DISCRETE if m.ACTION_SPACE is spaces.Box else ACT2
    with pytest.raises(ValueError) as ei:
        agents.check_spaces(name, OBS4, other)
    msg = str(ei.value)
    assert name in msg and other.describe() in msg and ("continuous" in msg and "discrete" in msg)
    cfg = m.make_config(sorted(m.PRESETS)[0])
    with pytest.raises(ValueError, match=name):
        m.init(cfg, jax.random.PRNGKey(0), OBS4, other, 2)


def test_actor_critic_agents_need_unit_boxes():
    with pytest.raises(ValueError, match=r"\[-1, 1\]"):
        ddpg.check_spaces(OBS4, spaces.Box(0.0, 2.0, (2,)))
    with pytest.raises(ValueError, match="flat observations"):
        td3.check_spaces(spaces.Box(0.0, 1.0, (4, 4)), ACT2)


def test_agent_registry():
    assert {"ddpg", "td3"} <= set(agents.list_agents())
    with pytest.raises(ValueError, match="unknown algorithm 'sac'"):
        agents.get("sac")
    with pytest.raises(ValueError, match="already registered"):
        agents.register("ddpg", "jaxnav.agents.ddpg")
    agents.register("test-missing", "jaxnav.optim")
    try:
        with pytest.raises(TypeError, match="Agent protocol"):
            agents.get("test-missing")
    finally:
        agents.unregister("test-missing")


# ---------------------------------------------------------------------------
# Distributional (C51) critics in TD3

def test_c51_projection_by_hand():
    cfg = td3.make_config("parallel", num_atoms=5, v_min=-2.0, v_max=2.0)  # atoms -2, -1, 0, 1, 2
    probs = jnp.array([[0.0, 0.0, 1.0, 0.0, 0.0],     # all mass on 0
                       [0.0, 0.0, 1.0, 0.0, 0.0],
                       [0.5, 0.0, 0.0, 0.0, 0.5],
                       [0.0, 0.0, 0.0, 0.0, 1.0]])
    reward = jnp.array([0.25, 0.0, 1.0, 5.0])
    discount = jnp.array([0.5, 0.0, 0.5, 0.5])
    out = np.asarray(td3.project(cfg, probs, reward, discount))
    want = np.array([[0, 0, 0.75, 0.25, 0],           # 0.25 sits a quarter of the way from 0 to 1
                     [0, 0, 1.0, 0, 0],               # terminal: all on r = 0
                     [0, 0, 0.5, 0, 0.5],             # 1 + 0.5 * (-2) = 0 and 1 + 0.5 * 2 = 2
                     [0, 0, 0, 0, 1.0]])              # beyond v_max: clipped onto it
    np.testing.assert_allclose(out, want, atol=1e-6)
    np.testing.assert_allclose(out.sum(1), 1.0, atol=1e-6)


def test_c51_td3_target_mean_and_learning():
    cfg = _small(td3, num_atoms=21, v_min=-5.0, v_max=5.0, normalize_obs=False, reward_scale=1.0,
                 target_noise=0.0, gamma=0.5, clipped_double_q=False)
    st = td3.init(cfg, jax.random.PRNGKey(0), OBS4, ACT2, 8)
    b = _batch(jax.random.PRNGKey(2))
    y = np.asarray(td3.td_target(cfg, st, b, jax.random.PRNGKey(3)))
    assert y.shape == (64, 21)
    np.testing.assert_allclose(y.sum(1), 1.0, atol=1e-5)
    # the projection keeps the mean where nothing is clipped: E[y] = r + gamma * mean_i E[Z'_i]
    actor, critic = td3.networks(cfg, 4, 2)
    a2 = actor.apply(st.target_actor, b.next_obs)
    q = [td3.q_value(cfg, critic.apply(jax.tree.map(lambda x: x[i], st.target_critic), b.next_obs, a2))
         for i in (0, 1)]
    want = np.asarray(b.reward + 0.5 * 0.5 * (q[0] + q[1]))
    ok = np.abs(np.asarray(b.reward)) < 2.0  # away from the clipped ends
    np.testing.assert_allclose((y * np.asarray(td3.support(cfg))).sum(1)[ok], want[ok], atol=1e-5)
    # clipped double Q picks the critic with the smaller mean, per sample
    cfg_min = dataclasses.replace(cfg, clipped_double_q=True)
    y_min = (np.asarray(td3.td_target(cfg_min, st, b, jax.random.PRNGKey(3))) * np.asarray(td3.support(cfg))).sum(1)
    want_min = np.asarray(b.reward + 0.5 * jnp.minimum(q[0], q[1]))
    np.testing.assert_allclose(y_min[ok], want_min[ok], atol=1e-5)
    with pytest.raises(ValueError, match="num_atoms"):
        td3.make_config("parallel", num_atoms=1)
    with pytest.raises(ValueError, match="v_min < v_max"):
        td3.make_config("parallel", num_atoms=11, v_min=1.0, v_max=1.0)


@pytest.mark.parametrize("name", ["ddpg", "td3"])
def test_preact_penalty_pulls_a_saturated_actor_back(name):
    """A tanh actor driven to |pre| ~ 10 gets ~no gradient from Q; the pre-tanh penalty brings it back."""
    m = MODULES[name]

    def pre_after(penalty):
        cfg = _small(m, normalize_obs=False, layer_norm=False, reward_scale=1.0, preact_penalty=penalty,
                     policy_delay=1) if name == "td3" else _small(m, normalize_obs=False, layer_norm=False,
                                                                   reward_scale=1.0, preact_penalty=penalty)
        st = m.init(cfg, jax.random.PRNGKey(0), OBS4, ACT2, 8)
        actor = st.actor
        actor[-1]["b"] = actor[-1]["b"] + 10.0  # saturated: tanh'(10) ~ 8e-9
        st = st._replace(actor=actor)
        a, _ = ddpg.networks(cfg, 4, 2)
        b = _batch(jax.random.PRNGKey(1))
        pi, pen = ddpg.actor_outputs(cfg, a, st.actor, b.obs)
        np.testing.assert_allclose(np.asarray(pi), np.asarray(a.apply(st.actor, b.obs)), atol=1e-6)
        upd = jax.jit(lambda s, k: m.update(cfg, s, b, k)[0])
        for i in range(200):
            st = upd(st, jax.random.PRNGKey(i))
        pre = dataclasses.replace(a, final_activation="linear").apply(st.actor, b.obs)
        return float(jnp.mean(jnp.abs(pre)))

    stuck, freed = pre_after(0.0), pre_after(1e-2)
    assert stuck > 9.0, stuck
    assert freed < 0.8 * stuck, (freed, stuck)


def test_angle_inputs_feed_cos_sin_and_keep_the_rest():
    cfg = _small(ddpg, normalize_obs=False, angle_inputs=(1,))
    st = ddpg.init(cfg, jax.random.PRNGKey(0), OBS4, ACT2, 8)
    obs = jnp.array([[0.5, np.pi - 1e-4, 2.0, 3.0], [0.5, -np.pi + 1e-4, 2.0, 3.0]])
    x = ddpg._obs(cfg, st, obs)
    np.testing.assert_allclose(np.asarray(x[0]), [0.5, 2.0, 3.0, -1.0, 1e-4], atol=1e-6)
    # the two sides of the wrap are one input, so one action
    np.testing.assert_allclose(np.asarray(ddpg.policy(cfg, st, obs)[0]), np.asarray(ddpg.policy(cfg, st, obs)[1]),
                               atol=1e-3)


@pytest.mark.parametrize("name", ["ddpg", "td3"])
def test_angle_inputs_outside_the_observation_fail_before_compile(name):
    m = MODULES[name]
    with pytest.raises(ValueError, match=r"angle_inputs \[7\] are outside the observation's 4 entries"):
        m.init(_small(m, angle_inputs=(7,)), jax.random.PRNGKey(0), OBS4, ACT2, 8)
    with pytest.raises(ValueError, match="distinct indices"):
        _small(m, angle_inputs=(1, 1))


def test_angle_inputs_learn_a_heading_task_across_the_wrap():
    """Reward -(a0 - sin(theta))^2 with theta uniform in [-pi, pi): the best action is continuous in the
    heading but the raw input jumps at +-pi. With angle_inputs the actor matches sin(theta) near the wrap."""
    cfg = _small(ddpg, batch_size=128, actor_lr=1e-3, critic_lr=1e-3, layer_norm=False, normalize_obs=False,
                 reward_scale=1.0, max_grad_norm=None, angle_inputs=(0,))

    def best(obs):
        return jnp.stack([jnp.sin(obs[:, 0]), jnp.cos(obs[:, 0])], 1)

    st = ddpg.init(cfg, jax.random.PRNGKey(0), OBS4, ACT2, 8)

    @jax.jit
    def train(st, key):
        def body(st, k):
            k1, k2, k3 = jax.random.split(k, 3)
            obs = jax.random.uniform(k1, (128, 4), minval=-np.pi, maxval=np.pi)
            act = jax.random.uniform(k2, (128, 2), minval=-1, maxval=1)
            r = -jnp.sum((act - best(obs)) ** 2, axis=1)
            return ddpg.update(cfg, st, Transition(obs, act, r, obs, jnp.ones(128), jnp.zeros(128)), k3)
        return jax.lax.scan(body, st, jax.random.split(key, 1500))

    st, _ = train(st, jax.random.PRNGKey(1))
    theta = jnp.concatenate([jnp.linspace(np.pi - 0.3, np.pi - 1e-3, 16), jnp.linspace(-np.pi + 1e-3, -np.pi + 0.3, 16)])
    obs = jnp.concatenate([theta[:, None], jnp.zeros((32, 3))], 1)
    err = float(jnp.max(jnp.abs(ddpg.policy(cfg, st, obs) - best(obs))))
    assert err < 0.2, err

