"""Hand-written Adam/AdamW against the spec's float64 values and against optax."""
import numpy as np
import jax
import jax.numpy as jnp
import pytest

from jaxnav import optim


def _run(opt, params, grad_fn, steps):
    state = opt.init(params)
    out = []
    for _ in range(steps):
        upd, state = opt.update(grad_fn(params), state, params)
        params = optim.apply_updates(params, upd)
        out.append(params)
    return out, state


def test_adam_matches_spec_check_values_float64():
    with jax.enable_x64(True):
        x0 = jnp.array([1.0, -2.0, 0.5], dtype=jnp.float64)
        grad = jax.grad(lambda x: jnp.sum(x ** 2))
        traj, state = _run(optim.adam(0.1), x0, grad, 3)
        assert traj[0].dtype == jnp.float64
        expected = [[0.9000000005, -1.9000000002, 0.4000000010],
                    [0.8004122287, -1.8001664861, 0.3011874217],
                    [0.7015862729, -1.7006233920, 0.2048712526]]
        for got, want in zip(traj, expected):
            np.testing.assert_allclose(np.asarray(got), want, rtol=0, atol=1e-9)
        assert int(state.count) == 3


def _random_tree(key):
    k = jax.random.split(key, 4)
    return {"layers": [{"w": jax.random.normal(k[0], (5, 3)), "b": jax.random.normal(k[1], (3,))},
                       {"w": jax.random.normal(k[2], (3, 2))}],
            "scalar": jax.random.normal(k[3], ())}


@pytest.mark.parametrize("kind", ["adam", "adamw", "adam_clip", "adamw_clip"])
def test_agrees_with_optax_over_100_steps(kind):
    import optax  # test-only oracle
    params = _random_tree(jax.random.PRNGKey(0))
    lr, wd, clip = 3e-2, 0.1, 0.5
    if kind == "adam":
        ours, theirs = optim.adam(lr), optax.adam(lr)
    elif kind == "adamw":
        ours, theirs = optim.adamw(lr, weight_decay=wd), optax.adamw(lr, weight_decay=wd)
    elif kind == "adam_clip":
        ours = optim.adam(lr, max_grad_norm=clip)
        theirs = optax.chain(optax.clip_by_global_norm(clip), optax.adam(lr))
    else:
        ours = optim.adamw(lr, weight_decay=wd, max_grad_norm=clip)
        theirs = optax.chain(optax.clip_by_global_norm(clip), optax.adamw(lr, weight_decay=wd))

    # A loss whose gradients change every step (random targets), so both
    # moments and the clipping are exercised, not just a constant gradient.
    def loss(p, key):
        leaves = jax.tree.leaves(p)
        tgt = [jax.random.normal(jax.random.fold_in(key, i), x.shape) for i, x in enumerate(leaves)]
        return sum(jnp.sum((x - 3.0 * t) ** 2) for x, t in zip(leaves, tgt))

    @jax.jit
    def step(p_ours, s_ours, p_opt, s_opt, key):
        g1 = jax.grad(loss)(p_ours, key)
        u1, s_ours = ours.update(g1, s_ours, p_ours)
        g2 = jax.grad(loss)(p_opt, key)
        u2, s_opt = theirs.update(g2, s_opt, p_opt)
        return optim.apply_updates(p_ours, u1), s_ours, optax.apply_updates(p_opt, u2), s_opt

    p1, p2 = params, params
    s1, s2 = ours.init(p1), theirs.init(p2)
    for i in range(100):
        p1, s1, p2, s2 = step(p1, s1, p2, s2, jax.random.PRNGKey(i))
    moved = max(float(jnp.max(jnp.abs(a - b))) for a, b in
                zip(jax.tree.leaves(p1), jax.tree.leaves(params)))
    assert moved > 0.5  # the comparison is not between two untouched trees
    for a, b in zip(jax.tree.leaves(p1), jax.tree.leaves(p2)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-6, atol=1e-6)


def test_clip_by_global_norm_scales_only_when_over():
    tree = {"a": jnp.array([3.0, 0.0]), "b": jnp.array([[4.0]])}  # norm 5
    clipped = optim.clip_by_global_norm(tree, 1.0)
    np.testing.assert_allclose(float(optim.global_norm(clipped)), 1.0, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(clipped["a"]), [0.6, 0.0], rtol=1e-6)
    same = optim.clip_by_global_norm(tree, 10.0)
    np.testing.assert_array_equal(np.asarray(same["b"]), [[4.0]])
    zero = optim.clip_by_global_norm({"z": jnp.zeros(3)}, 1.0)
    assert np.all(np.isfinite(np.asarray(zero["z"])))


def test_weight_decay_shrinks_params_with_zero_grad():
    p = {"w": jnp.ones(3)}
    opt = optim.adamw(0.1, weight_decay=0.5)
    upd, _ = opt.update({"w": jnp.zeros(3)}, opt.init(p), p)
    np.testing.assert_allclose(np.asarray(upd["w"]), -0.05, rtol=1e-6)


@pytest.mark.parametrize("kw", [dict(lr=-1e-3), dict(lr=0.0), dict(lr=1e-3, b1=1.0),
                                dict(lr=1e-3, weight_decay=-1.0), dict(lr=1e-3, max_grad_norm=0.0)])
def test_bad_hyperparameters_raise(kw):
    with pytest.raises(ValueError):
        optim.Adam(**kw)
