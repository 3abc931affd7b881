"""Checkpoints: every array of the training carry as an .npz of NumPy leaves plus a JSON header.

The carry holds params, optimiser states, replay, normaliser, env states, the RNG key and
counters, so a resumed run replays the same compiled chunks from the same carry and ends
bit-identical to a straight run. Writes are atomic (a crash leaves the old checkpoint or
the new one).
"""
from __future__ import annotations

import json
import os

import jax
import jax.numpy as jnp
import numpy as np

CHECKPOINT = "checkpoint.npz"


def save(path: str, carry, meta: dict) -> None:
    leaves = [np.asarray(x) for x in jax.tree.leaves(jax.device_get(carry))]
    arrays = {f"leaf_{i:05d}": x for i, x in enumerate(leaves)}
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def read_meta(path: str) -> dict:
    with np.load(path) as z:
        return json.loads(z["meta"].tobytes().decode())


def load(path: str, template):
    """(carry, meta); `template` is a carry of the same configuration (shapes and dtypes are checked)."""
    leaves_t, treedef = jax.tree.flatten(template)
    with np.load(path) as z:
        meta = json.loads(z["meta"].tobytes().decode())
        n = len([k for k in z.files if k.startswith("leaf_")])
        if n != len(leaves_t):
            raise ValueError(f"checkpoint {path} has {n} arrays, this configuration needs "
                             f"{len(leaves_t)}")
        leaves = []
        for i, t in enumerate(leaves_t):
            x = z[f"leaf_{i:05d}"]
            if x.shape != t.shape or x.dtype != t.dtype:
                raise ValueError(f"checkpoint array {i} is {x.shape} {x.dtype}, expected "
                                 f"{t.shape} {t.dtype}")
            leaves.append(jnp.asarray(x))
    return jax.tree.unflatten(treedef, leaves), meta
