"""Observation and action spaces: what an env accepts and emits, as frozen (jit-static) values.

    Box(low, high, shape, dtype="float32")   a continuous box; low / high a number or one per element
    Discrete(n, dtype="int32")               the integers 0 .. n-1 (a scalar action)

Both are frozen dataclasses (hashable: pass them as static arguments of jitted functions)
with `sample(key, batch_shape=())` and `contains(x)` that work under jit. `Box.sample`
draws uniformly where both bounds are finite, from N(0, 1) where neither is, and from a
shifted exponential where only one is (gymnasium's rule).

`Box.one_sided` names dimensions that a task means as one-sided commands (the navigation
task's forward speed: a[1] in [-1, 1] is the study's sigmoid head); exploration noise that
follows the study (DDPG's epsilon noise) pushes those only toward `high`.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Union

import jax
import jax.numpy as jnp
import numpy as np


def _as_bound(value, shape: tuple[int, ...], name: str):
    """A float (one value for every element) or nested tuples of floats of `shape`."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        return float(arr)
    try:
        arr = np.broadcast_to(arr, shape)
    except ValueError:
        raise ValueError(f"Box {name} has shape {arr.shape}, which does not fit the space's shape {shape}") \
            from None
    flat = arr.reshape(-1)
    if np.all(flat == flat[0]):
        return float(flat[0])
    return _tuplify(arr.tolist())


def _tuplify(x):
    return tuple(_tuplify(v) for v in x) if isinstance(x, list) else float(x)


@dataclasses.dataclass(frozen=True)
class Box:
    """Continuous values in [low, high] of a fixed shape."""
    low: Union[float, tuple]
    high: Union[float, tuple]
    shape: tuple[int, ...]
    dtype: str = "float32"
    one_sided: tuple[int, ...] = ()   # flat indices of one-sided command dimensions (see module doc)

    def __post_init__(self):
        shape = (int(self.shape),) if np.ndim(self.shape) == 0 else tuple(int(s) for s in self.shape)
        if any(s < 0 for s in shape):
            raise ValueError(f"Box shape must be non-negative, got {shape}")
        if not jnp.issubdtype(jnp.dtype(self.dtype), jnp.floating):
            raise ValueError(f"Box dtype must be a float type, got {self.dtype!r} (use Discrete for integers)")
        object.__setattr__(self, "shape", shape)
        object.__setattr__(self, "dtype", jnp.dtype(self.dtype).name)
        object.__setattr__(self, "low", _as_bound(self.low, shape, "low"))
        object.__setattr__(self, "high", _as_bound(self.high, shape, "high"))
        if np.any(np.isnan(self.low_array)) or np.any(np.isnan(self.high_array)):
            raise ValueError("Box bounds must not be NaN")
        if np.any(self.low_array > self.high_array):
            raise ValueError(f"Box needs low <= high everywhere, got low={self.low}, high={self.high}")
        sided = tuple(int(i) for i in self.one_sided)
        if any(not 0 <= i < self.size for i in sided):
            raise ValueError(f"Box one_sided indices {sided} out of range for {self.size} elements")
        object.__setattr__(self, "one_sided", sided)

    @property
    def size(self) -> int:
        """Number of elements (the brax `action_size` / `observation_size`)."""
        return int(math.prod(self.shape))

    @property
    def low_array(self) -> np.ndarray:
        return np.broadcast_to(np.asarray(self.low, np.float64), self.shape)

    @property
    def high_array(self) -> np.ndarray:
        return np.broadcast_to(np.asarray(self.high, np.float64), self.shape)

    @property
    def bounded(self) -> bool:
        return bool(np.all(np.isfinite(self.low_array)) and np.all(np.isfinite(self.high_array)))

    def sample(self, key: jax.Array, batch_shape: tuple[int, ...] = ()) -> jax.Array:
        shape = tuple(batch_shape) + self.shape
        dtype = jnp.dtype(self.dtype)
        if self.bounded:
            # scalar bounds stay Python floats: the same draw as jax.random.uniform(key, shape, minval=lo, maxval=hi)
            lo = self.low if isinstance(self.low, float) else jnp.asarray(self.low_array, dtype)
            hi = self.high if isinstance(self.high, float) else jnp.asarray(self.high_array, dtype)
            return jax.random.uniform(key, shape, dtype, minval=lo, maxval=hi)
        lo, hi = jnp.asarray(self.low_array, dtype), jnp.asarray(self.high_array, dtype)
        k_u, k_n, k_e = jax.random.split(key, 3)
        uniform = jax.random.uniform(k_u, shape, dtype, minval=jnp.where(jnp.isfinite(lo), lo, 0.0),
                                     maxval=jnp.where(jnp.isfinite(hi), hi, 1.0))
        normal = jax.random.normal(k_n, shape, dtype)
        expo = jax.random.exponential(k_e, shape, dtype)
        lo_ok, hi_ok = jnp.isfinite(lo), jnp.isfinite(hi)
        return jnp.where(lo_ok & hi_ok, uniform, jnp.where(lo_ok, lo + expo, jnp.where(hi_ok, hi - expo, normal)))

    def contains(self, x) -> jax.Array:
        """True if `x` has this shape (after any batch dimensions) and lies within the bounds."""
        x = jnp.asarray(x)
        if x.shape[x.ndim - len(self.shape):] != self.shape or x.ndim < len(self.shape):
            return jnp.asarray(False)
        if not jnp.issubdtype(x.dtype, jnp.floating) and not jnp.issubdtype(x.dtype, jnp.integer):
            return jnp.asarray(False)
        ok = (x >= jnp.asarray(self.low_array)) & (x <= jnp.asarray(self.high_array))
        return jnp.all(ok)

    def describe(self) -> str:
        return f"Box(low={self.low}, high={self.high}, shape={self.shape})"


@dataclasses.dataclass(frozen=True)
class Discrete:
    """One integer action in {0, ..., n - 1}."""
    n: int
    dtype: str = "int32"

    def __post_init__(self):
        if int(self.n) != self.n or int(self.n) < 1:
            raise ValueError(f"Discrete needs n >= 1, got {self.n}")
        if not jnp.issubdtype(jnp.dtype(self.dtype), jnp.integer):
            raise ValueError(f"Discrete dtype must be an integer type, got {self.dtype!r}")
        object.__setattr__(self, "n", int(self.n))
        object.__setattr__(self, "dtype", jnp.dtype(self.dtype).name)

    @property
    def shape(self) -> tuple[int, ...]:
        return ()

    @property
    def size(self) -> int:
        """The number of choices (a Q head's width; brax's `action_size` of a discrete env)."""
        return self.n

    def sample(self, key: jax.Array, batch_shape: tuple[int, ...] = ()) -> jax.Array:
        return jax.random.randint(key, tuple(batch_shape), 0, self.n, jnp.dtype(self.dtype))

    def contains(self, x) -> jax.Array:
        x = jnp.asarray(x)
        if not jnp.issubdtype(x.dtype, jnp.integer):
            return jnp.asarray(False)
        return jnp.all((x >= 0) & (x < self.n))

    def describe(self) -> str:
        return f"Discrete({self.n})"


Space = Union[Box, Discrete]


def kind(space) -> str:
    """'continuous' (Box) or 'discrete' (Discrete), for error messages."""
    if isinstance(space, Box):
        return "continuous"
    if isinstance(space, Discrete):
        return "discrete"
    raise TypeError(f"not a jaxnav space: {space!r}")


def kind_of_type(space_type: type) -> str:
    """'continuous' for Box, 'discrete' for Discrete."""
    return {Box: "continuous", Discrete: "discrete"}[space_type]


def zeros(space) -> jax.Array:
    """One element of `space` filled with zeros (the example item that shapes a replay buffer)."""
    return jnp.zeros(space.shape, jnp.dtype(space.dtype))


__all__ = ["Box", "Discrete", "Space", "kind", "kind_of_type", "zeros"]
