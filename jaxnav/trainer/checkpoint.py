"""Checkpoints: every array of the training carry as an .npz of NumPy leaves plus a JSON header.

The carry holds params, optimiser states, replay, normaliser, env states, the RNG key and
counters, so a resumed run replays the same compiled chunks from the same carry and ends
bit-identical to a straight run. Writes are atomic (a crash leaves the old checkpoint or
the new one).

Sized for people, still exact (the default): the replay buffer dominates, so it is stored
without what the carry already says twice or not at all, and read back bit for bit:
- a large array's all-zero tail (the part of a ring buffer not written yet) is dropped and
  its shape recorded: a 100k-step run in a 1M buffer stores a tenth of it;
- `next_obs` is stored as the rows where it differs from `obs` `num_envs` rows later (a
  transition's next observation is the same env's next observation, except across resets
  and the ring's write position), so observations are stored about once.
Measured (TD3 `parallel`, 512 corridor envs, 1M-transition buffer; load 27): 17.8 MB after
100k env steps (format 1: 238 MB), 128 MB with the buffer full; `compress=True` 12.0 / 90 MB
at 3-12x the save time (16 / 54 s against 5.5 / 4.5 s), so it is not the default.
`replay=False` leaves the replay buffer out (5.4 MB there): a run resumed from it refills an
empty buffer, so it is NOT bit-identical to an uninterrupted run (`load` warns).
"""
from __future__ import annotations

import json
import os
import warnings
from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np

CHECKPOINT = "checkpoint.npz"
TRIM_MIN_BYTES = 1 << 20   # arrays from 1 MiB on lose their zero tail
FORMAT = 2                  # 1: every leaf as is (still read)


def _name(k) -> str:
    for attr in ("name", "key", "idx"):
        if hasattr(k, attr):
            return str(getattr(k, attr))
    return str(k)


def _paths(tree):
    """(leaves, their paths as tuples of names) of a pytree."""
    flat, _ = jax.tree_util.tree_flatten_with_path(tree)
    return [x for _, x in flat], [tuple(_name(k) for k in p) for p, _ in flat]


def _rows_bytes(x: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(x).reshape(x.shape[0], -1).view(np.uint8).reshape(x.shape[0], -1)


def _used_rows(x: np.ndarray) -> int:
    """1 + the index of the last row holding any non-zero byte (0 for an all-zero array)."""
    nz = np.flatnonzero(_rows_bytes(x).any(axis=1))
    return int(nz[-1]) + 1 if len(nz) else 0


def _encode(leaves, paths, shift: Optional[int], replay: bool):
    """The arrays to store and, per leaf, how to rebuild it."""
    arrays, recipe = {}, []
    where = {p: i for i, p in enumerate(paths)}
    for i, (x, p) in enumerate(zip(leaves, paths)):
        key = f"leaf_{i:05d}"
        if not replay and p[:1] == ("replay",):
            recipe.append({"kind": "template"})
            continue
        obs_i = where.get(p[:-1] + ("obs",)) if p[-1:] == ("next_obs",) else None
        if (shift and obs_i is not None and x.ndim >= 1 and x.shape == leaves[obs_i].shape
                and x.dtype == leaves[obs_i].dtype and x.shape[0] > shift):
            expect = np.roll(leaves[obs_i], -shift, axis=0)   # expect[j] = obs[(j + shift) % capacity]
            diff = np.flatnonzero((_rows_bytes(x) != _rows_bytes(expect)).any(axis=1))
            arrays[key + "_rows"] = diff.astype(np.int64)
            arrays[key] = x[diff]
            recipe.append({"kind": "next_obs", "obs": obs_i, "shift": shift, "shape": list(x.shape)})
            continue
        if x.ndim >= 1 and x.nbytes >= TRIM_MIN_BYTES:
            used = _used_rows(x)
            if used < x.shape[0]:
                arrays[key] = x[:used]
                recipe.append({"kind": "trimmed", "shape": list(x.shape)})
                continue
        arrays[key] = x
        recipe.append({"kind": "plain"})
    return arrays, recipe


def save(path: str, carry, meta: dict, replay: bool = True, compress: bool = False) -> dict:
    """Write `carry` and `meta` to `path` (atomically). replay=False leaves the replay buffer
    out (smaller; resume is then not bit-identical). compress: zlib on top (np.savez_compressed;
    slower, little gain on float data). Returns {"bytes": file size, "replay_bytes": the
    replay buffer's share before compression}."""
    leaves = [np.asarray(x) for x in jax.tree.leaves(jax.device_get(carry))]
    _, paths = _paths(carry)
    shift = (meta.get("train_config") or {}).get("num_envs")
    arrays, recipe = _encode(leaves, paths, shift, replay)
    replay_bytes = sum(v.nbytes for k, v in arrays.items()
                       if paths[int(k[5:10])][:1] == ("replay",))
    # "leaves": every array's shape and dtype, so a resume checks its configuration from the header
    # alone, before anything compiles (jaxnav.trainer.resume.check_shapes)
    header = {**meta, "checkpoint_format": FORMAT, "replay_saved": bool(replay), "recipe": recipe,
              "leaves": [[list(x.shape), str(x.dtype)] for x in leaves]}
    arrays["meta"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        (np.savez_compressed if compress else np.savez)(f, **arrays)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return {"bytes": os.path.getsize(path), "replay_bytes": int(replay_bytes)}


def read_meta(path: str) -> dict:
    with np.load(path) as z:
        return json.loads(z["meta"].tobytes().decode())


def describe(path: str, sizes: dict) -> str:
    """One line for a run's output: where the checkpoint is and how big."""
    mb = sizes["bytes"] / 2 ** 20
    meta = read_meta(path)
    if not meta.get("replay_saved", True):
        return f"checkpoint {path}: {mb:.1f} MB without the replay buffer (a resume refills it: not bit-identical)"
    return (f"checkpoint {path}: {mb:.1f} MB ({sizes['replay_bytes'] / 2 ** 20:.1f} MB of it the replay buffer; "
            "without it: --checkpoint-no-replay, resume then not bit-identical)")


def load(path: str, template):
    """(carry, meta); `template` is a carry of the same configuration (shapes and dtypes are
    checked). A checkpoint saved without its replay buffer takes the template's (warns)."""
    leaves_t, treedef = jax.tree.flatten(template)
    with np.load(path) as z:
        meta = json.loads(z["meta"].tobytes().decode())
        recipe = meta.get("recipe") or [{"kind": "plain"}] * len([k for k in z.files if k.startswith("leaf_")
                                                                  and k.endswith(tuple("0123456789"))])
        if len(recipe) != len(leaves_t):
            raise ValueError(f"checkpoint {path} has {len(recipe)} arrays, this configuration needs "
                             f"{len(leaves_t)}")
        out: list = [None] * len(leaves_t)
        order = sorted(range(len(recipe)), key=lambda i: recipe[i]["kind"] == "next_obs")  # obs first
        for i in order:
            r, t, key = recipe[i], leaves_t[i], f"leaf_{i:05d}"
            if r["kind"] == "template":
                out[i] = np.asarray(t)
                continue
            x = z[key]
            if r["kind"] == "trimmed":
                full = np.zeros(r["shape"], x.dtype)
                full[:x.shape[0]] = x
                x = full
            elif r["kind"] == "next_obs":
                full = np.roll(out[r["obs"]], -r["shift"], axis=0)
                full[z[key + "_rows"]] = x
                x = full
            if x.shape != t.shape or x.dtype != t.dtype:
                raise ValueError(f"checkpoint array {i} is {x.shape} {x.dtype}, expected "
                                 f"{t.shape} {t.dtype}")
            out[i] = x
    if not meta.get("replay_saved", True):
        warnings.warn(f"{path} holds no replay buffer: resuming with a fresh one (updates wait until it "
                      "holds learning_starts transitions again); the run is not bit-identical to an "
                      "uninterrupted one", stacklevel=2)
    return jax.tree.unflatten(treedef, [jnp.asarray(x) for x in out]), meta
