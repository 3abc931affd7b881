"""Data-parallel training over devices and hosts with JAX's own runtime (GSPMD, `jax.distributed`).

One 1-D mesh (axis ``"data"``) over the devices of every process. The env batch (every leaf of
the env state and the per-env episode trackers), the replay ring (its `capacity` axis) and the
learner's batch (`batch_size` axis) are split over it with `NamedSharding`; the agent
(parameters, optimiser state, exploration state) is replicated. The chunk is the trainer's own
(`jaxnav.trainer.loop.make_chunk`, unchanged) jitted with those shardings: XLA's SPMD
partitioner keeps the env step local to each device and inserts the collectives, i.e. the
all-reduce that averages the gradients over the batch, the gather of sampled transitions
from the sharded ring and the sums of the logged statistics.

The arithmetic is the single-device run's: same sampled indices, same random numbers
(`jax_threefry_partitionable`, JAX's default, makes a draw independent of its sharding),
same global batch. What differs is the order of floating-point additions inside the
partitioned reductions (gradient sums, loss means), so a run on D devices matches one
device to float32 rounding per update; over many updates the difference grows as any
rounding difference does in training (see the README's "Scaling" section for the measured
tolerance).

CPU devices: `set_host_device_count(n)` (before JAX starts its backend) makes XLA expose n
CPU devices (`--xla_force_host_platform_device_count`). Hosts: `initialize()` calls
`jax.distributed.initialize` from arguments or the environment variables
JAXNAV_COORDINATOR (or JAX_COORDINATOR_ADDRESS), JAXNAV_NUM_PROCESSES (JAX_NUM_PROCESSES)
and JAXNAV_PROCESS_ID (JAX_PROCESS_ID); CPU collectives go through gloo.

    from jaxnav.trainer import distributed
    distributed.set_host_device_count(2)        # first, before any JAX computation
    res = train(env, tcfg, devices=2)           # or devices=distributed.make_mesh()
"""
from __future__ import annotations

import dataclasses
import os
import re
from typing import Any, Optional, Sequence

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

AXIS = "data"
PyTree = Any
_FLAG = "--xla_force_host_platform_device_count"
ENV_COORDINATOR = ("JAXNAV_COORDINATOR", "JAX_COORDINATOR_ADDRESS")
ENV_NUM_PROCESSES = ("JAXNAV_NUM_PROCESSES", "JAX_NUM_PROCESSES")
ENV_PROCESS_ID = ("JAXNAV_PROCESS_ID", "JAX_PROCESS_ID")


# ---------------------------------------------------------------- devices and processes

def _backend_started() -> bool:
    from jax._src import xla_bridge
    return bool(xla_bridge.backends_are_initialized())


def set_host_device_count(n: int) -> None:
    """Expose `n` CPU devices (XLA_FLAGS --xla_force_host_platform_device_count); call before JAX computes."""
    n = int(n)
    if n < 1:
        raise ValueError(f"devices must be >= 1, got {n}")
    flags = re.sub(rf"{_FLAG}=\d+", "", os.environ.get("XLA_FLAGS", "")).strip()
    new = f"{flags} {_FLAG}={n}".strip()
    if _backend_started():
        if os.environ.get("XLA_FLAGS", "").strip() == new:
            return
        raise RuntimeError(f"set_host_device_count({n}) after JAX started its backend: call it first "
                           "(before any JAX computation)")
    os.environ["XLA_FLAGS"] = new


def devices_from_argv(argv: Sequence[str]) -> Optional[int]:
    """The value of `--devices N` / `--devices=N` in argv (None if absent), without parsing the rest.

    The CLIs call this before anything touches JAX, so the host device count can still be set."""
    for i, a in enumerate(argv):
        value = a.split("=", 1)[1] if a.startswith("--devices=") else (
            argv[i + 1] if a == "--devices" and i + 1 < len(argv) else None)
        if value is not None:
            try:
                n = int(value)
            except ValueError:
                n = 0
            if n < 1:
                raise ValueError(f"--devices must be an integer >= 1, got {value!r}")
            return n
    return None


def prepare_cpu_devices(argv: Sequence[str]) -> Optional[int]:
    """`--devices N` in argv -> N CPU devices (only where JAX runs on the CPU); returns N or None.

    N counts the devices of every process: with P processes (JAXNAV_NUM_PROCESSES) each exposes
    N / P, so the mesh of N devices spans them all and each process steps its own share."""
    n = devices_from_argv(argv)
    processes = _env(ENV_NUM_PROCESSES, int) or 1
    if n is not None and processes > 1 and n % processes:
        raise ValueError(f"--devices {n}: with {processes} processes the devices are split evenly over them; "
                         f"give a multiple of {processes}")
    if n is not None and os.environ.get("JAX_PLATFORMS", "cpu").split(",")[0] in ("", "cpu"):
        set_host_device_count(n // processes)
    return n


def command_devices(n: Optional[int]) -> Any:
    """What a command's `--devices N` (None: not given) trains on: N devices, or with several processes
    and no --devices every device of every process (each process its own share of the envs, one
    run); None: the plain single-device path."""
    if n is None and jax.process_count() > 1:
        return jax.device_count()
    return n


def _env(names, cast=str):
    for name in names:
        if os.environ.get(name, "") != "":
            return cast(os.environ[name])
    return None


def initialize(coordinator_address: Optional[str] = None, num_processes: Optional[int] = None,
               process_id: Optional[int] = None, **kwargs) -> bool:
    """`jax.distributed.initialize` from the arguments or the environment (module docstring).

    Returns False (and does nothing) for a single process with no coordinator given. On CPU the
    cross-process collectives use gloo (`jax_cpu_collectives_implementation`)."""
    coordinator_address = coordinator_address or _env(ENV_COORDINATOR)
    num_processes = num_processes if num_processes is not None else _env(ENV_NUM_PROCESSES, int)
    process_id = process_id if process_id is not None else _env(ENV_PROCESS_ID, int)
    if coordinator_address is None and (num_processes or 1) == 1:
        return False
    if coordinator_address is None or num_processes is None or process_id is None:
        raise ValueError("multi-process training needs a coordinator address, the process count and this "
                         f"process's id (got {coordinator_address!r}, {num_processes!r}, {process_id!r}); "
                         f"set them as arguments or {ENV_COORDINATOR[0]}, {ENV_NUM_PROCESSES[0]}, "
                         f"{ENV_PROCESS_ID[0]}")
    if not 0 <= process_id < num_processes:
        raise ValueError(f"process id {process_id} is not in [0, {num_processes})")
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(coordinator_address=coordinator_address, num_processes=num_processes,
                               process_id=process_id, **kwargs)
    return True


def make_mesh(devices: Any = None) -> Mesh:
    """A 1-D ("data") mesh: None = every device of every process, an int = the first n, or a device list."""
    if isinstance(devices, Mesh):
        return devices
    every = jax.devices()
    if devices is None:
        chosen = every
    elif isinstance(devices, (int, np.integer)):
        if not 1 <= int(devices) <= len(every):
            raise ValueError(f"devices={devices}: {len(every)} device(s) available "
                             f"({jax.process_count()} process(es)); on CPU pass --devices N "
                             f"(or call set_host_device_count(N) before JAX starts)")
        chosen = every[:int(devices)]
        missing = sorted({d.process_index for d in every} - {d.process_index for d in chosen})
        if missing:
            raise ValueError(f"devices={devices}: the first {devices} of the {len(every)} devices leave out "
                             f"process(es) {missing}; every process must hold a share (with {jax.process_count()} "
                             f"processes give a multiple of {jax.process_count()} up to {len(every)})")
    else:
        chosen = list(devices)
    return Mesh(np.array(chosen), (AXIS,))


# ---------------------------------------------------------------- shardings of the loop

def _batched(x, size: int) -> bool:
    """Whether a leaf has leading axis `size` (an env or learner batch), i.e. goes on the data axis."""
    return hasattr(x, "shape") and len(x.shape) >= 1 and x.shape[0] == size


def _constrain(tree, size: int, mesh: Mesh):
    """Put every leaf with leading axis `size` on the data axis (inside jit)."""
    spec = NamedSharding(mesh, P(AXIS))
    return jax.tree.map(lambda x: jax.lax.with_sharding_constraint(x, spec) if _batched(x, size) else x, tree)


class _ShardedEnv:
    """The batched env with its state split over the mesh; each device steps its own envs.

    The step runs under `shard_map`: every device steps, and auto-resets, its own num_envs / D envs
    (the auto-reset's gather of finished envs and its batch-wide branch stay on that device). As one
    global batch partitioned by XLA (GSPMD) those crossed devices at every step, and 2 CPU devices
    stepped slower than one (benchmarks.scaling, partition gspmd vs shard_map). Every env's
    values are the same either way (its reset uses its own key)."""

    def __init__(self, benv, num_envs: int, mesh: Mesh):
        self._benv, self._n, self._mesh = benv, num_envs, mesh

    def reset(self, rng):
        return _constrain(self._benv.reset(rng), self._n, self._mesh)

    def step(self, state, action):
        from jax import shard_map
        specs = jax.tree.map(lambda x: P(AXIS) if _batched(x, self._n) else P(), state)
        # the in_specs place the inputs on the data axis (no separate constraint needed)
        fn = shard_map(self._benv.step, mesh=self._mesh, in_specs=(specs, P(AXIS)), out_specs=specs,
                       check_vma=False)
        return fn(state, action)

    def __getattr__(self, name):
        return getattr(self._benv, name)


def check_divisible(num_envs: int, batch_size: int, mesh: Mesh) -> None:
    d = mesh.devices.size
    if num_envs % d:
        raise ValueError(f"num_envs={num_envs} must be a multiple of the {d} devices")
    if batch_size % d:
        raise ValueError(f"batch_size={batch_size} must be a multiple of the {d} devices")


def shard_loop(loop, mesh: Mesh):
    """The same `Loop` with the env batch and the learner's batch constrained to the data axis."""
    rp = loop.replay
    bs, mesh_ = rp.batch_size, mesh
    check_divisible(loop.num_envs, bs, mesh)

    def sample(state, key, step=0):
        batch, smp = rp.sample(state, key, step)
        return _constrain(batch, bs, mesh_), _constrain(smp, bs, mesh_)

    return dataclasses.replace(loop, benv=_ShardedEnv(loop.benv, loop.num_envs, mesh),
                               replay=dataclasses.replace(rp, sample=sample))


def carry_shardings(loop, carry, mesh: Mesh) -> PyTree:
    """Per leaf of the trainer's `Carry`: the env batch and the replay ring split, the rest replicated."""
    d = mesh.devices.size
    split, rep = NamedSharding(mesh, P(AXIS)), NamedSharding(mesh, P())
    n = loop.num_envs
    capacity = getattr(loop.acfg, "buffer_size", None)

    def by_size(sizes):
        def one(x):
            shape = np.shape(x)
            return split if len(shape) >= 1 and shape[0] in sizes and shape[0] % d == 0 else rep
        return one

    per_env = by_size({n})
    ring = by_size({capacity} if capacity else set())
    return type(carry)(
        agent=jax.tree.map(lambda x: rep, carry.agent),
        replay=jax.tree.map(ring, carry.replay),
        env_state=jax.tree.map(per_env, carry.env_state),
        new_episode=per_env(carry.new_episode), ep_return=per_env(carry.ep_return),
        ep_events=jax.tree.map(per_env, carry.ep_events),
        key=rep, vsteps=rep, updates=rep)


def place(tree: PyTree, shardings: PyTree) -> PyTree:
    """Host or single-device values (identical on every process) -> global arrays with `shardings`.

    Works across processes: each one fills only its addressable shards from its own full copy."""
    def one(x, s):
        x = np.asarray(jax.device_get(x))
        # dtype: a process holding none of the mesh's devices builds no shard to read it from
        return jax.make_array_from_callback(x.shape, s, lambda idx: x[idx], dtype=x.dtype)
    return jax.tree.map(one, tree, shardings)


def replicated(mesh: Mesh) -> NamedSharding:
    return NamedSharding(mesh, P())


def compile_chunk(loop, carry, devices: Any = None):
    """(sharded loop, placed carry, compiled chunk) for `devices` (see `make_mesh`).

    The chunk's carry keeps its shardings from call to call; its per-iteration statistics come
    back replicated (every process can read them)."""
    from jaxnav.trainer.loop import make_chunk

    mesh = make_mesh(devices)
    sloop = shard_loop(loop, mesh)
    shardings = carry_shardings(sloop, carry, mesh)
    carry = place(carry, shardings)
    fn = jax.jit(make_chunk(sloop), in_shardings=(shardings,), out_shardings=(shardings, replicated(mesh)))
    compiled = fn.lower(carry).compile()
    barrier("jaxnav_chunk_compiled")
    return sloop, carry, compiled


def barrier(name: str, timeout_s: float = 1800.0) -> None:
    """Wait until every process got here (no-op for one process).

    Compiles take seconds to minutes and differ between processes; gloo gives a peer only
    30 s to join the first collective, so processes meet here once their chunk is compiled."""
    if jax.process_count() == 1:
        return
    from jax._src import distributed as jax_distributed
    jax_distributed.global_state.client.wait_at_barrier(name, int(timeout_s * 1000))


def gather(tree: PyTree) -> PyTree:
    """Global arrays -> host NumPy on every process (for checkpoints and checks)."""
    if jax.process_count() == 1:
        return jax.device_get(tree)
    from jax.experimental import multihost_utils
    return multihost_utils.process_allgather(tree, tiled=True)


__all__ = ["AXIS", "set_host_device_count", "devices_from_argv", "prepare_cpu_devices", "initialize",
           "command_devices", "make_mesh", "shard_loop", "carry_shardings", "place", "compile_chunk", "gather", "barrier",
           "check_divisible"]
