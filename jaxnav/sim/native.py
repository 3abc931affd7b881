"""Dynamic physics through MuJoCo's C engine (`mujoco.rollout`) from inside jitted code.

On a CPU, MJX's contact physics runs slower than MuJoCo's own C stepping of the same
model (shared/spec/mjx_pitfalls.md; benchmarks/). This stepper hands a whole batch of
physics states to `mujoco.rollout` through `jax.pure_callback`, so the jitted,
vmapped env keeps its pure `step(state, action)` while the physics runs natively on a
thread pool. The lidar, reward and resets stay in JAX.

The state crosses the callback as mjSTATE_FULLPHYSICS (time, qpos, qvel, act, ...),
stored in float32 on the JAX side between control steps.
"""
from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import rollout

FULLPHYSICS = mujoco.mjtState.mjSTATE_FULLPHYSICS


class NativeStepper:
    """`step(state, ctrl)` runs `substeps` mj_step calls per env on a MuJoCo thread pool."""

    def __init__(self, mj_model: mujoco.MjModel, substeps: int, nthread: int | None = None):
        self.model = mj_model
        self.substeps = int(substeps)
        self.nthread = int(nthread or os.cpu_count() or 1)
        self.nstate = mujoco.mj_stateSize(mj_model, FULLPHYSICS)
        self.nu = mj_model.nu
        self._datas = [mujoco.MjData(mj_model) for _ in range(self.nthread)]
        self._pool = rollout.Rollout(nthread=self.nthread)

    def pack(self, data) -> jax.Array:
        """The FULLPHYSICS vector of MJX data (time, qpos, qvel, act; this model has no history)."""
        parts = [jnp.reshape(data.time, (1,)), data.qpos, data.qvel, data.act]
        vec = jnp.concatenate([jnp.asarray(p, jnp.float32) for p in parts])
        if vec.shape[-1] != self.nstate:
            raise ValueError(f"native physics supports models whose state is time+qpos+qvel+act "
                             f"({vec.shape[-1]} values), this one has {self.nstate}")
        return vec

    def unpack(self, data, vec):
        nq, nv = self.model.nq, self.model.nv
        return data.replace(time=vec[0], qpos=vec[1:1 + nq], qvel=vec[1 + nq:1 + nq + nv],
                            act=vec[1 + nq + nv:self.nstate])

    def _host_step(self, state, ctrl):
        state = np.asarray(state)
        batch = state.shape[:-1]
        flat = np.ascontiguousarray(state.reshape(-1, self.nstate), np.float64)
        control = np.repeat(np.asarray(ctrl, np.float64).reshape(-1, 1, self.nu), self.substeps, axis=1)
        out, _ = self._pool.rollout(self.model, self._datas, flat, control, nstep=self.substeps)
        return out[:, -1].reshape(batch + (self.nstate,)).astype(np.float32)

    def _host_step_sensors(self, state, ctrl):
        state = np.asarray(state)
        batch = state.shape[:-1]
        flat = np.ascontiguousarray(state.reshape(-1, self.nstate), np.float64)
        control = np.repeat(np.asarray(ctrl, np.float64).reshape(-1, 1, self.nu), self.substeps, axis=1)
        # the solver's warm start is not part of the state: start each call cold, so a result never
        # depends on which thread's MjData (and which env's last solve) ran it
        warm = np.zeros((flat.shape[0], self.model.nv))
        out, sensors = self._pool.rollout(self.model, self._datas, flat, control, nstep=self.substeps,
                                          initial_warmstart=warm)
        return (out[:, -1].reshape(batch + (self.nstate,)).astype(np.float32),
                sensors[:, -1].reshape(batch + (self.model.nsensordata,)).astype(np.float32))

    def step_sensors(self, state: jax.Array, ctrl: jax.Array) -> tuple[jax.Array, jax.Array]:
        """`step`, and the sensor readings of the last physics step (as `d.sensordata` after mj_step)."""
        batch = state.shape[:-1]
        shapes = (jax.ShapeDtypeStruct(state.shape, jnp.float32),
                  jax.ShapeDtypeStruct(batch + (self.model.nsensordata,), jnp.float32))
        return jax.pure_callback(self._host_step_sensors, shapes, state, jnp.asarray(ctrl, jnp.float32),
                                 vmap_method="broadcast_all")

    def step(self, state: jax.Array, ctrl: jax.Array) -> jax.Array:
        return jax.pure_callback(self._host_step, jax.ShapeDtypeStruct(state.shape, jnp.float32), state,
                                 jnp.asarray(ctrl, jnp.float32), vmap_method="broadcast_all")
