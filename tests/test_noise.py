"""The lidar's Gaussian draws (jaxnav.sim.noise): moments and tails against N(0, 1), both methods."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav
from jaxnav.envs import nav
from jaxnav.sim import lidar, noise

N_KEYS = 1 << 14   # x 24 beams: 393k draws; standard errors below are for this many
Z_TAILS = (1.0, 2.0, 3.0, 3.5)


def _phi_tail(z):
    return 0.5 * math.erfc(z / math.sqrt(2))   # P(Z > z)


@pytest.fixture(scope="module", params=noise.DRAWS)
def draws(request):
    keys = jax.random.split(jax.random.PRNGKey(11), N_KEYS)
    _, z, _ = jax.jit(jax.vmap(lambda k: nav._draws(k, 24, request.param)))(keys)
    return request.param, np.asarray(z, np.float64)


def test_moments_match_standard_normal(draws):
    name, z = draws
    x = z.ravel()
    n = x.size
    # 5 standard errors of each sample moment under N(0, 1): var(z)=1, var(z^2)=2, var(z^3)=15, var(z^4)=96
    assert abs(x.mean()) < 5 / math.sqrt(n), name
    assert abs(np.mean(x ** 2) - 1) < 5 * math.sqrt(2 / n), name
    assert abs(np.mean(x ** 3)) < 5 * math.sqrt(15 / n), name
    assert abs(np.mean(x ** 4) - 3) < 5 * math.sqrt(96 / n), name


def test_tails_match_standard_normal(draws):
    name, z = draws
    x = z.ravel()
    n = x.size
    for t in Z_TAILS:
        p = 2 * _phi_tail(t)
        seen = np.mean(np.abs(x) > t)
        assert abs(seen - p) < 5 * math.sqrt(p * (1 - p) / n), (name, t, seen, p)
    # Kolmogorov-Smirnov distance to the N(0, 1) CDF: 1.63 / sqrt(n) is its 1 % critical value
    xs = np.sort(x)
    cdf = 0.5 * (1 + np.vectorize(math.erf)(xs[:: 97] / math.sqrt(2)))
    emp = (np.arange(0, n, 97) + 1) / n
    assert np.max(np.abs(cdf - emp)) < 1.63 / math.sqrt(n) + 97 / n, name


def test_beams_and_steps_are_independent(draws):
    name, z = draws
    assert abs(np.corrcoef(z[:, 0], z[:, 1])[0, 1]) < 5 / math.sqrt(N_KEYS), name
    assert abs(np.corrcoef(z[:-1, 3], z[1:, 3])[0, 1]) < 5 / math.sqrt(N_KEYS), name


def test_table_is_the_exact_cell_means():
    """The table's own moments (every entry has probability 2^-16): mean 0, variance and kurtosis of N(0, 1)
    less only the within-cell spread; its entries increase and the tails sit where N(0, 1) puts them."""
    v = noise.table_values().astype(np.float64)
    assert v.shape == (1 << noise.TABLE_BITS,)
    assert np.all(np.diff(v) > 0)
    assert abs(v.mean()) < 1e-7
    assert 1 - 1e-5 < np.mean(v ** 2) <= 1.0
    assert abs(np.mean(v ** 4) - 3) < 1e-3
    for t in Z_TAILS + (4.0,):
        assert abs(np.mean(v > t) - _phi_tail(t)) <= 2.0 ** -16, t
    # a cell's mean lies inside its cell: between the quantiles of its edges
    from scipy.special import ndtri
    i = np.array([1, 100, 30000, 65000])
    n = v.size
    assert np.all((ndtri(i / n) < v[i]) & (v[i] < ndtri((i + 1) / n)))


def test_table_follows_the_exact_draw_closely():
    """Same bits, both methods: the table is the exact quantile up to its cell width (inner cells)."""
    bits = jax.random.bits(jax.random.PRNGKey(3), (200_000,), jnp.uint32)
    e, t = np.asarray(noise.exact(bits)), np.asarray(noise.table(bits))
    inner = np.abs(e) < 3
    assert np.max(np.abs(e - t)[inner]) < 2e-3
    assert np.all(np.sign(e[np.abs(e) > 1e-3]) == np.sign(t[np.abs(e) > 1e-3]))


def test_noise_draw_is_selectable_and_checked():
    with pytest.raises(ValueError, match="noise_draw"):
        lidar.LidarConfig(noise_draw="fast")
    with pytest.raises(ValueError, match="noise_draw"):
        noise.standard_normal(jnp.zeros(3, jnp.uint32), "box-muller")
    exact = jaxnav.make("corridor", **{"lidar.noise_draw": "exact"})
    table = jaxnav.make("corridor", **{"lidar.noise_draw": "table"})
    s_e, s_t = exact.reset(jax.random.PRNGKey(0)), table.reset(jax.random.PRNGKey(0))
    a, b = np.asarray(s_e.info["ranges"]), np.asarray(s_t.info["ranges"])
    # same bits, same noise up to the table's cell width times sigma; not identical
    assert np.max(np.abs(a - b)) < 1e-3 and not np.array_equal(a, b)
