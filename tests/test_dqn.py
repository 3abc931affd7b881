"""DQN / QR-DQN: RMSprop against optax, losses on hand-computed cases, exploration and target
schedules, training through the real trainer with exact resume, and the space checks."""
import csv
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.base import State

import jaxnav
from jaxnav import agents, optim, spaces, trainer
from jaxnav.agents import dqn, qrdqn
from jaxnav.envs.base import JaxnavEnv, TaskOutcomes
from jaxnav.replay import Transition


# ------------------------------------------------------------------ RMSprop

@pytest.mark.parametrize("eps_in_sqrt", [False, True])
def test_rmsprop_agrees_with_optax_over_100_steps(eps_in_sqrt):
    import optax  # test-only oracle
    k = jax.random.split(jax.random.PRNGKey(0), 3)
    params = {"w": jax.random.normal(k[0], (5, 3)), "b": jax.random.normal(k[1], (3,))}
    lr, rho, eps = 1e-2, 0.9, 1e-6
    ours = optim.rmsprop(lr, rho=rho, eps=eps, eps_in_sqrt=eps_in_sqrt)
    theirs = optax.rmsprop(lr, decay=rho, eps=eps, eps_in_sqrt=eps_in_sqrt)

    def loss(p, key):
        t = jax.random.normal(key, (5, 3))
        return jnp.sum((p["w"] - 3 * t) ** 2) + jnp.sum(jnp.sin(p["b"]) * t[0])

    @jax.jit
    def step(p1, s1, p2, s2, key):
        u1, s1 = ours.update(jax.grad(loss)(p1, key), s1, p1)
        u2, s2 = theirs.update(jax.grad(loss)(p2, key), s2, p2)
        return optim.apply_updates(p1, u1), s1, optax.apply_updates(p2, u2), s2

    p1, p2 = params, params
    s1, s2 = ours.init(p1), theirs.init(p2)
    for i in range(100):
        p1, s1, p2, s2 = step(p1, s1, p2, s2, jax.random.PRNGKey(i))
    assert max(float(jnp.max(jnp.abs(a - b))) for a, b in zip(jax.tree.leaves(p1), jax.tree.leaves(params))) > 0.3
    for a, b in zip(jax.tree.leaves(p1), jax.tree.leaves(p2)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-5)
    assert int(s1.count) == 100


def test_rmsprop_first_step_by_hand_and_bad_values():
    opt = optim.RMSprop(0.1, rho=0.9, eps=1e-6)
    u, st = opt.update({"x": jnp.array([2.0])}, opt.init({"x": jnp.array([1.0])}), {"x": jnp.array([1.0])})
    # nu = 0.1 * 4 = 0.4; update = -0.1 * 2 / (sqrt(0.4) + 1e-6)
    np.testing.assert_allclose(float(u["x"][0]), -0.2 / (0.4 ** 0.5 + 1e-6), rtol=1e-6)
    for bad in (dict(lr=0.0), dict(rho=1.0), dict(eps=-1.0)):
        with pytest.raises(ValueError):
            optim.RMSprop(**{"lr": 0.1, **bad})


# ------------------------------------------------------------------ losses by hand

def _linear_state(cfg, w, w_target, n_actions=2):
    st = dqn.init(cfg, jax.random.PRNGKey(0), spaces.Box(0, 1, (2,)), spaces.Discrete(n_actions), 1)
    layer = lambda m: [{"w": jnp.asarray(m, jnp.float32), "b": jnp.zeros(np.shape(m)[1])}]
    return st._replace(q=layer(w), target_q=layer(w_target), steps=jnp.int32(5_000))  # past the online bootstrap, before a copy


def _batch(term=0.0, obs=(1.0, 0.0), action=1, reward=0.5, next_obs=(0.0, 1.0)):
    return Transition(obs=jnp.array([obs]), action=jnp.array([action], jnp.int32), reward=jnp.array([reward]),
                      next_obs=jnp.array([next_obs]), terminated=jnp.array([term]), truncated=jnp.zeros(1))


@pytest.mark.parametrize("double, term, loss, want_y, want_loss", [
    # Q(s) = [1, 2] (a = 1: 2); target Q'(s') = [5, 1], online Q(s') = [3, 4]
    (False, 0.0, "huber", 0.5 + 0.9 * 5, 5.0 - 2.0 - 0.5),   # |td| = 3 > 1: |td| - 0.5
    (True, 0.0, "huber", 0.5 + 0.9 * 1, 0.5 * 0.6 ** 2),     # online picks a' = 1, the target values it 1
    (False, 1.0, "mse", 0.5, 1.5 ** 2),                     # terminal: y = r
])
def test_dqn_td_target_and_loss_by_hand(double, term, loss, want_y, want_loss):
    cfg = dqn.make_config("sb3", hidden=(), gamma=0.9, double=double, loss=loss, max_grad_norm=None)
    st = _linear_state(cfg, [[1.0, 2.0], [3.0, 4.0]], [[0.0, 0.0], [5.0, 1.0]])
    batch = _batch(term)
    np.testing.assert_allclose(float(dqn.td_target(cfg, st, batch)[0]), want_y, rtol=1e-6)
    _, info = dqn.update(cfg, st, batch, jax.random.PRNGKey(0))
    np.testing.assert_allclose(float(info["loss"]), want_loss, rtol=1e-5)
    np.testing.assert_allclose(float(info["q_mean"]), 2.0)
    np.testing.assert_allclose(float(info["q_max"]), 2.0)


def test_dqfd_margin_loss_by_hand_only_on_demonstrations_and_off_by_default():
    # Q(s) = [1, 2]; margin 0.8. Demonstrated a_E = 1 leads by 1 >= 0.8: max(1 + 0.8, 2) - 2 = 0.
    # a_E = 0: max(1, 2 + 0.8) - 1 = 1.8. TD part for a = 0: y = 0.5 + 0.9 * 5 = 5, |td| = 4: huber 3.5.
    cfg = dqn.make_config("sb3", hidden=(), gamma=0.9, max_grad_norm=None, demo_margin_weight=2.0)
    st = _linear_state(cfg, [[1.0, 2.0], [3.0, 4.0]], [[0.0, 0.0], [5.0, 1.0]])
    q = jnp.array([[1.0, 2.0], [1.0, 2.0]])
    np.testing.assert_allclose(float(dqn.margin_loss(cfg, q, jnp.array([1, 1]), jnp.ones(2))), 0.0, atol=1e-7)
    np.testing.assert_allclose(float(dqn.margin_loss(cfg, q, jnp.array([0, 0]), jnp.ones(2))), 1.8, rtol=1e-6)
    # averaged over the demonstrations only: one demo (1.8) and one agent sample (would be 0)
    np.testing.assert_allclose(float(dqn.margin_loss(cfg, q, jnp.array([0, 1]), jnp.array([1.0, 0.0]))), 1.8, rtol=1e-6)
    assert float(dqn.margin_loss(cfg, q, jnp.array([0, 0]), jnp.zeros(2))) == 0.0
    b = _batch(action=0)
    for mask, want in ((None, 3.5), (jnp.zeros(1), 3.5), (jnp.ones(1), 3.5 + 2.0 * 1.8)):
        _, info = dqn.update(cfg, st, b, jax.random.PRNGKey(0), demo_mask=mask)
        np.testing.assert_allclose(float(info["loss"]), want, rtol=1e-5)
    off = dqn.make_config("sb3", hidden=(), gamma=0.9, max_grad_norm=None)   # default weight 0: no margin term
    _, info = dqn.update(off, st, b, jax.random.PRNGKey(0), demo_mask=jnp.ones(1))
    np.testing.assert_allclose(float(info["loss"]), 3.5, rtol=1e-5)
    # the margin's gradient raises Q(s, a_E) and lowers the leading other action's: a pure-margin
    # step (TD loss zero: terminal, y = r = Q(s, 0) = 1) moves the greedy action toward a_E = 0
    sgd = dqn.make_config("sb3", hidden=(), max_grad_norm=None, demo_margin_weight=1.0, lr=0.05)
    st2 = _linear_state(sgd, [[1.0, 2.0], [3.0, 4.0]], [[0.0, 0.0], [5.0, 1.0]])
    for _ in range(40):
        st2, _ = dqn.update(sgd, st2, _batch(term=1.0, action=0, reward=1.0), jax.random.PRNGKey(0),
                            demo_mask=jnp.ones(1))
    q_after = np.asarray(dqn.q_values(sgd, st2.q, jnp.array([[1.0, 0.0]])))[0]
    assert q_after[0] > q_after[1]
    with pytest.raises(ValueError, match="demo_margin"):
        dqn.make_config("sb3", demo_margin_weight=-1.0)


def test_qrdqn_adds_the_margin_on_its_mean_quantiles():
    cfg = qrdqn.make_config("sb3", hidden=(8,), n_quantiles=4, demo_margin_weight=3.0)
    st = qrdqn.init(cfg, jax.random.PRNGKey(1), spaces.Box(0, 1, (2,)), spaces.Discrete(3), 1)
    b = Transition(obs=jnp.array([[0.3, 0.7], [0.9, 0.1]]), action=jnp.array([2, 0], jnp.int32),
                   reward=jnp.array([0.5, -1.0]), next_obs=jnp.array([[0.1, 0.2], [0.5, 0.5]]),
                   terminated=jnp.zeros(2), truncated=jnp.zeros(2))
    _, plain = qrdqn.update(cfg, st, b, jax.random.PRNGKey(0))
    _, demo = qrdqn.update(cfg, st, b, jax.random.PRNGKey(0), demo_mask=jnp.array([1.0, 0.0]))
    q = dqn.q_values(cfg, st.q, b.obs)
    want = 3.0 * float(dqn.margin_loss(cfg, q[:1], b.action[:1], jnp.ones(1)))
    assert want > 0
    np.testing.assert_allclose(float(demo["loss"]) - float(plain["loss"]), want, rtol=1e-4)


def test_robotis_preset_bootstraps_from_online_net_first_and_scales_mse():
    cfg = dqn.make_config("robotis", hidden=(), dropout=0.0, gamma=0.9)
    st = _linear_state(cfg, [[1.0, 2.0], [3.0, 4.0]], [[0.0, 0.0], [5.0, 1.0]])
    early = st._replace(steps=jnp.int32(100))   # <= 2000 steps: the online net, max Q(s') = 4
    np.testing.assert_allclose(float(dqn.td_target(cfg, early, _batch())[0]), 0.5 + 0.9 * 4, rtol=1e-6)
    np.testing.assert_allclose(float(dqn.td_target(cfg, st, _batch())[0]), 0.5 + 0.9 * 5, rtol=1e-6)
    _, info = dqn.update(cfg, st, _batch(), jax.random.PRNGKey(0))
    np.testing.assert_allclose(float(info["loss"]), 3.0 ** 2 / 5, rtol=1e-5)   # Keras mse over 5 outputs


def test_value_rescale_n_step_discount_and_lr_decay_by_hand():
    x = jnp.array([-5000.0, -60.0, -0.5, 0.0, 2.0, 3000.0])
    np.testing.assert_allclose(np.asarray(dqn.h(jnp.array([3.0, -8.0]))), [1 + 3e-3, -2 - 8e-3], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(dqn.h_inv(dqn.h(x))), np.asarray(x), rtol=1e-4, atol=1e-4)
    cfg = dqn.make_config("sb3", hidden=(), gamma=0.9, value_rescale=True, max_grad_norm=None)
    st = _linear_state(cfg, [[1.0, 2.0], [3.0, 4.0]], [[0.0, 0.0], [5.0, 1.0]])
    # the target net holds h(Q): max h(Q'(s')) = 5 -> y = h(0.5 + 0.9 h^-1(5))
    want = dqn.h(0.5 + 0.9 * dqn.h_inv(jnp.float32(5.0)))
    np.testing.assert_allclose(float(dqn.td_target(cfg, st, _batch())[0]), float(want), rtol=1e-6)
    plain = dqn.make_config("sb3", hidden=(), gamma=0.9)
    # n-step: the sample's own discount gamma^k replaces gamma
    np.testing.assert_allclose(float(dqn.td_target(plain, st, _batch(), jnp.array([0.5]))[0]), 0.5 + 0.5 * 5)
    lr = dqn.make_config("sb3", lr=1e-3, lr_end=1e-5, lr_decay_steps=1000)
    np.testing.assert_allclose([float(dqn.lr_factor(lr, st._replace(steps=jnp.int32(n)))) for n in (0, 500, 5000)],
                               [1.0, 0.505, 0.01], rtol=1e-5)
    with pytest.raises(ValueError, match="lr_end"):
        dqn.make_config("sb3", lr=1e-3, lr_end=1e-2, lr_decay_steps=10)
    fast = qrdqn.make_config("reward-shaping-fast")
    assert fast.n_quantiles == 25 and fast.value_rescale and fast.double and fast.lr_end == 1e-5


def test_quantile_huber_loss_by_hand_and_against_sb3_contrib():
    # current quantiles [0, 2] at taus [0.25, 0.75], target [1, 3]:
    # i=0: u=1 -> .25*.5, u=3 -> .25*2.5; i=1: u=-1 -> .25*.5, u=1 -> .75*.5; sum over i, mean over j
    got = qrdqn.quantile_huber_loss(jnp.array([[0.0, 2.0]]), jnp.array([[1.0, 3.0]]))
    np.testing.assert_allclose(float(got[0]), ((0.125 + 0.125) + (0.625 + 0.375)) / 2, rtol=1e-6)
    import torch  # in the test extra: a missing torch fails the test, it does not skip it
    from sb3_contrib.common.utils import quantile_huber_loss as theirs
    cur = np.random.default_rng(0).normal(size=(8, 20)).astype(np.float32)
    tgt = np.random.default_rng(1).normal(size=(8, 20)).astype(np.float32) * 2
    ref = float(theirs(torch.tensor(cur), torch.tensor(tgt), sum_over_quantiles=True))
    np.testing.assert_allclose(float(jnp.mean(qrdqn.quantile_huber_loss(jnp.asarray(cur), jnp.asarray(tgt)))),
                               ref, rtol=1e-5)


def test_robotis_fast_is_the_robotis_recipe_without_online_bootstrap_and_with_linear_epsilon():
    fast, rob = dqn.make_config("robotis-fast"), dqn.make_config("robotis")
    changed = {k for k in dataclasses.asdict(rob) if getattr(fast, k) != getattr(rob, k)}
    assert changed == {"online_bootstrap_steps", "eps_schedule", "exploration_steps"}
    assert fast.online_bootstrap_steps == 0 and fast.eps_schedule == "linear"
    # the bootstrap net is the target net from the first update, and epsilon falls with transitions acted
    st = dqn.init(fast, jax.random.PRNGKey(0), spaces.Box(0, 1, (3,)), spaces.Discrete(5), 1)
    st = st._replace(q=jax.tree.map(lambda x: x + 1.0, st.q), steps=jnp.int32(10))
    assert all(bool(jnp.all(a == b)) for a, b in zip(jax.tree.leaves(dqn.bootstrap_params(fast, st)),
                                                     jax.tree.leaves(st.target_q)))
    np.testing.assert_allclose(float(dqn.epsilon(fast, st._replace(steps=jnp.int32(3000)), 0.0)),
                               1.0 + 0.5 * (0.05 - 1.0), rtol=1e-6)


def test_robotis_sb3like_is_robotis_fast_optimised_as_sb3():
    fast, like = dqn.make_config("robotis-fast"), dqn.make_config("robotis-sb3like")
    changed = {k: getattr(like, k) for k in dataclasses.asdict(fast) if getattr(like, k) != getattr(fast, k)}
    assert changed == {"dropout": 0.0, "optimizer": "adam", "loss": "huber", "loss_scale": 1.0,
                       "target_update": "steps", "target_update_every": 500, "max_grad_norm": 10.0}
    assert (like.lr, like.adam_eps, like.batch_size, like.hidden, like.online_bootstrap_steps, like.eps_end) == \
        (2.5e-4, 1e-8, 64, (64, 64), 0, 0.05)
    assert qrdqn.make_config("robotis-sb3like").optimizer == "adam"
    from experiments import robotis
    # robotis-fast stays the default on every stage (stage 4 via the CLI: 47/48/45 vs 47/40/48 of 50)
    assert {robotis.parse_args(["--stage", str(s)]).preset for s in (1, 2, 3, 4)} == {"robotis-fast"}
    assert robotis.parse_args(["--stage", "4", "--preset", "robotis-sb3like"]).preset == "robotis-sb3like"


@pytest.mark.parametrize("kappa", [1.0, 0.5])
def test_sorted_quantile_huber_loss_equals_the_dense_one_values_and_gradients(kappa):
    # by hand first (as above), then random quantiles with ties and |u| = kappa boundaries, N != N'
    got = qrdqn.quantile_huber_loss_sorted(jnp.array([[0.0, 2.0]]), jnp.array([[1.0, 3.0]]))
    np.testing.assert_allclose(float(got[0]), ((0.125 + 0.125) + (0.625 + 0.375)) / 2, rtol=1e-6)
    for scale, n_cur, n_tgt in ((1.0, 20, 13), (50.0, 200, 200)):
        cur = jax.random.normal(jax.random.PRNGKey(0), (8, n_cur)) * scale + 30
        tgt = jax.random.normal(jax.random.PRNGKey(1), (8, n_tgt)) * scale + 30
        tgt = tgt.at[0, :3].set(cur[0, :3]).at[1, :2].set(cur[1, 5] + kappa)
        grad = lambda f: jax.value_and_grad(lambda c: jnp.sum(f(c, tgt, kappa)))(cur)  # noqa: E731
        (v_d, g_d), (v_s, g_s) = grad(qrdqn.quantile_huber_loss_dense), grad(qrdqn.quantile_huber_loss_sorted)
        np.testing.assert_allclose(float(v_s), float(v_d), rtol=1e-5)
        np.testing.assert_allclose(np.asarray(g_s), np.asarray(g_d), atol=1e-5 * max(1.0, float(jnp.max(jnp.abs(g_d)))))
    assert qrdqn.quantile_huber_loss(cur, tgt, kappa).shape == (8,)   # 200 x 200 pairs: the sorted path


def test_qrdqn_update_by_hand_on_a_linear_quantile_head():
    cfg = qrdqn.make_config("sb3", hidden=(), n_quantiles=2, gamma=0.5, max_grad_norm=None)
    st = qrdqn.init(cfg, jax.random.PRNGKey(0), spaces.Box(0, 1, (2,)), spaces.Discrete(2), 1)
    # outputs [a0q0, a0q1, a1q0, a1q1]; s = [1, 0]: action 1 quantiles [0, 2]
    w = jnp.array([[9.0, 9.0, 0.0, 2.0], [0.0, 0.0, 1.0, 3.0]])
    wt = jnp.array([[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 3.0]])   # target at s' = [0, 1]: a' = 1, [1, 3]
    st = st._replace(q=[{"w": w, "b": jnp.zeros(4)}], target_q=[{"w": wt, "b": jnp.zeros(4)}],
                     steps=jnp.int32(100))
    batch = _batch(reward=0.5)
    np.testing.assert_allclose(np.asarray(qrdqn.target_quantiles(cfg, st, batch)[0]), [1.0, 2.0])
    _, info = qrdqn.update(cfg, st, batch, jax.random.PRNGKey(0))
    # current [0, 2], target [1, 2]: i=0: u=1 -> .25*.5, u=2 -> .25*1.5; i=1: u=-1 -> .25*.5, u=0 -> 0
    np.testing.assert_allclose(float(info["loss"]), ((0.125 + 0.125) + (0.375 + 0.0)) / 2, rtol=1e-5)
    np.testing.assert_allclose(float(info["q_mean"]), 1.0)


# ------------------------------------------------------------------ schedules

def test_epsilon_decays_per_finished_episode_and_target_copies_per_episode():
    cfg = dqn.make_config("robotis")
    st = dqn.init(cfg, jax.random.PRNGKey(0), spaces.Box(0, 1, (3,)), spaces.Discrete(5), 2)
    obs = jnp.zeros((2, 3))
    _, st = dqn.act(cfg, st, obs, jax.random.PRNGKey(1), jnp.array([True, True]))   # the start: no ending
    assert float(st.eps) == 1.0 and int(st.episodes) == 0
    _, st = dqn.act(cfg, st, obs, jax.random.PRNGKey(2), jnp.array([True, False]))
    _, st = dqn.act(cfg, st, obs, jax.random.PRNGKey(3), jnp.array([True, True]))
    np.testing.assert_allclose(float(st.eps), 0.99 ** 3, rtol=1e-6)
    assert int(st.episodes) == 3
    moved = st._replace(q=jax.tree.map(lambda x: x + 1.0, st.q))
    synced = dqn.sync_target(cfg, moved)
    assert all(np.allclose(a, b) for a, b in zip(jax.tree.leaves(synced.target_q), jax.tree.leaves(moved.q)))
    again = dqn.sync_target(cfg, synced._replace(q=jax.tree.map(lambda x: x + 1.0, synced.q)))
    assert all(np.allclose(a, b) for a, b in zip(jax.tree.leaves(again.target_q), jax.tree.leaves(synced.q)))
    floor = st._replace(eps=jnp.float32(0.0501))
    _, floor = dqn.act(cfg, floor, obs, jax.random.PRNGKey(4), jnp.array([True, True]))
    assert float(floor.eps) == pytest.approx(0.05)


def test_linear_epsilon_and_apex_spread():
    cfg = dqn.make_config("parallel", exploration_steps=100, eps_end=0.1)
    st = dqn.init(cfg, jax.random.PRNGKey(0), spaces.Box(0, 1, (3,)), spaces.Discrete(4), 10)
    np.testing.assert_allclose(np.asarray(st.eps_floor)[[0, -1]], [0.4, 0.4 ** 8], rtol=1e-5)
    st = st._replace(steps=jnp.int32(50))
    _, st = dqn.act(cfg, st, jnp.zeros((10, 3)), jax.random.PRNGKey(1), jnp.zeros(10, bool))
    np.testing.assert_allclose(float(st.eps), 1.0 - 0.5 * 0.9, rtol=1e-6)
    # all-greedy floors: a greedy net on identical states always picks the same action
    cfg0 = dqn.make_config("sb3", eps_start=0.0, eps_end=0.0)
    st0 = dqn.init(cfg0, jax.random.PRNGKey(0), spaces.Box(0, 1, (3,)), spaces.Discrete(4), 64)
    a, _ = dqn.act(cfg0, st0, jnp.ones((64, 3)), jax.random.PRNGKey(1), jnp.zeros(64, bool))
    assert len(set(np.asarray(a).tolist())) == 1
    cfg1 = dqn.make_config("sb3", eps_start=1.0, eps_end=1.0)
    a, _ = dqn.act(cfg1, dqn.init(cfg1, jax.random.PRNGKey(0), spaces.Box(0, 1, (3,)), spaces.Discrete(4), 400),
                   jnp.ones((400, 3)), jax.random.PRNGKey(1), jnp.zeros(400, bool))
    assert np.all(np.abs(np.bincount(np.asarray(a), minlength=4) / 400 - 0.25) < 0.08)


# ------------------------------------------------------------------ the trainer

class Chain(JaxnavEnv):
    """Cells 0..6, start at 3, actions left / stay / right; cell 6 is the goal (+1), cell 0 a fall (-1)."""
    outcomes = TaskOutcomes(events=(("reached", "at_goal"), ("fell", "off_edge")), goal="reached")
    observation_space = property(lambda self: spaces.Box(0.0, 1.0, (7,)))
    action_space = property(lambda self: spaces.Discrete(3))
    dt = property(lambda self: 1.0)
    episode_length = property(lambda self: 20)

    def reset(self, rng):
        z = jnp.zeros(())
        return State(None, jax.nn.one_hot(3, 7), z, z, {"at_goal": z, "off_edge": z},
                     {"cell": jnp.int32(3), "rng": rng, "terminated": z, "truncated": z})

    def step(self, state, action):
        cell = jnp.clip(state.info["cell"] + action - 1, 0, 6)
        goal, fall = (cell == 6).astype(jnp.float32), (cell == 0).astype(jnp.float32)
        done = jnp.maximum(goal, fall)
        return state.replace(obs=jax.nn.one_hot(cell, 7), reward=goal - fall - 0.01, done=done,
                             metrics={"at_goal": goal, "off_edge": fall},
                             info=dict(state.info, cell=cell, terminated=done))


@pytest.mark.parametrize("algo", ["dqn", "qrdqn"])
def test_learns_chain_through_trainer_and_resumes_exactly(algo, tmp_path):
    acfg = agents.make_config(algo, "sb3", hidden=(32,), lr=1e-3, gamma=0.9, batch_size=64,
                              buffer_size=10_000, learning_starts=256, random_steps=256, update_every=1,
                              target_update_every=200, exploration_steps=1500, eps_end=0.05,
                              **({"n_quantiles": 16, "adam_eps": 1e-6} if algo == "qrdqn" else {}))
    tcfg = trainer.TrainConfig(algo=algo, preset="sb3", num_envs=8, total_steps=8 * 25 * 12, chunk_steps=25,
                               seed=1)
    straight = trainer.train(Chain(), tcfg, acfg, out_dir=str(tmp_path / "a"), progress=False)
    ev = trainer.evaluate(Chain(), algo, acfg, straight.carry.agent, jax.random.PRNGKey(0), missions=4)
    assert ev["reached"] == 4, ev["outcomes"]
    assert straight.history[-1]["reached_rate"] > 0.8
    part = trainer.train(Chain(), tcfg, acfg, out_dir=str(tmp_path / "b"), progress=False, stop_after_chunks=5)
    assert len(part.history) == 5
    resumed = trainer.train(Chain(), None, None, resume=str(tmp_path / "b"), progress=False)
    for x, y in zip(jax.tree.leaves(straight.carry), jax.tree.leaves(resumed.carry)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    with open(tmp_path / "b" / "metrics.csv") as f:
        row = next(csv.DictReader(f))
    assert {"loss", "q_mean", "q_max", "eps"} <= set(row)


def test_discrete_agent_on_continuous_env_and_reverse_fail_before_compile():
    tcfg = trainer.TrainConfig(algo="dqn", preset="sb3", num_envs=4, total_steps=100, chunk_steps=5)
    with pytest.raises(ValueError, match=r"dqn needs a discrete \(Discrete\).*continuous.*Box"):
        trainer.train(jaxnav.make("corridor"), tcfg, progress=False)
    tcfg = trainer.TrainConfig(algo="qrdqn", preset="sb3", num_envs=4, total_steps=100, chunk_steps=5)
    with pytest.raises(ValueError, match=r"qrdqn needs a discrete \(Discrete\).*Box"):
        trainer.train(jaxnav.make("corridor"), tcfg, progress=False)

    class Boom(Chain):
        def reset(self, rng):
            raise AssertionError("env used before the spaces were checked")

    tcfg = trainer.TrainConfig(algo="td3", preset="parallel", num_envs=4, total_steps=100, chunk_steps=5)
    with pytest.raises(ValueError, match=r"td3 needs a continuous \(Box\).*Discrete\(3\)"):
        trainer.train(Boom(), tcfg, agents.make_config("td3", "parallel", buffer_size=1000, batch_size=8,
                                                       learning_starts=8), progress=False)


def test_bad_dqn_config_values_raise():
    for bad in (dict(eps_schedule="cosine"), dict(target_update="never"), dict(dropout=1.0), dict(lr=0.0),
                dict(eps_end=2.0)):
        with pytest.raises(ValueError, match=next(iter(bad)) if "eps_end" not in bad else "eps_end"):
            dqn.make_config("robotis", **bad)
    with pytest.raises(ValueError, match="n_quantiles"):
        qrdqn.make_config("sb3", n_quantiles=0)
