"""Standard normal draws from 32 hashed bits: the exact inverse CDF or a fine table lookup.

The lidar adds N(0, sigma^2) range noise to every beam of every env at every step; in a
batch of thousands of envs the inverse normal CDF (`ndtri`: a log, a square root and three
rational branches, all evaluated under `where`) was about half of the kinematic step.

* ``"exact"``: `ndtri` of the 24 high bits as a uniform in the open interval (0, 1) (the
  original draw; every pinned regression run uses it).
* ``"table"``: the 16 high bits index a table of 2^16 cell means of N(0, 1): entry i is
  E[Z | Z in cell i], cell i = [q(i / 2^16), q((i + 1) / 2^16)] with q the normal quantile.
  Every cell has probability exactly 2^-16, so the mean is exactly 0 and each tail
  probability P(Z > z) is exact at the cell edges (steps of 1.5e-5); the variance is 1 less
  the within-cell variance (1 - 1.5e-6, nearly all of it in the two outermost cells, which
  stand for |Z| > 4.17 at their conditional mean 4.39; the fourth moment is 2.9998). One
  gather per beam instead of the rational approximation. With the study's sigma = 1 cm the
  only visible change is that the outermost 3e-5 of draws land at 4.39 sigma instead of
  spreading over 4.17-5.4 sigma (exact's own cap: 24 bits give at most 5.4 sigma).

`standard_normal(bits, draw)` is what `jaxnav.sim.lidar.LidarConfig.standard_normal` calls.
"""
from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

DRAWS = ("exact", "table")
TABLE_BITS = 16


def uniform_open(bits: jax.Array) -> jax.Array:
    """uint32 bits -> float32 uniforms in the open interval (0, 1) from the 24 high bits."""
    return ((bits >> 8).astype(jnp.float32) + 0.5) * np.float32(2.0 ** -24)


def exact(bits: jax.Array) -> jax.Array:
    """N(0, 1) by the inverse CDF of the 24 high bits (finite: the uniform never reaches 0 or 1)."""
    return jax.scipy.special.ndtri(uniform_open(bits))


@functools.lru_cache(maxsize=None)
def table_values(table_bits: int = TABLE_BITS) -> np.ndarray:
    """The 2^table_bits cell means of N(0, 1) (float32), computed in float64 (scipy, a jax dependency).

    E[Z | a < Z < b] = (phi(a) - phi(b)) / P(a < Z < b), and P = 2^-table_bits for every cell.
    """
    from scipy.special import ndtri

    n = 1 << table_bits
    inner = ndtri(np.arange(1, n, dtype=np.float64) / n)
    pdf = np.concatenate([[0.0], np.exp(-0.5 * inner ** 2) / math.sqrt(2 * math.pi), [0.0]])
    means = (pdf[:-1] - pdf[1:]) * n
    means = 0.5 * (means - means[::-1])   # symmetric to the last bit: the mean is exactly 0
    return means.astype(np.float32)


def table(bits: jax.Array) -> jax.Array:
    """N(0, 1) by looking up the 16 high bits in `table_values()`."""
    values = jnp.asarray(table_values(TABLE_BITS))
    return values[(bits >> (32 - TABLE_BITS)).astype(jnp.int32)]


_FUNCS = {"exact": exact, "table": table}


def check_draw(draw: str) -> str:
    if draw not in _FUNCS:
        raise ValueError(f"noise_draw must be one of {list(DRAWS)}, got {draw!r}")
    return draw


def standard_normal(bits: jax.Array, draw: str = "exact") -> jax.Array:
    """uint32 hashed bits -> N(0, 1) draws of the same shape by method `draw` (see DRAWS)."""
    return _FUNCS[check_draw(draw)](bits)


__all__ = ["DRAWS", "TABLE_BITS", "uniform_open", "exact", "table", "table_values", "standard_normal",
           "check_draw"]
