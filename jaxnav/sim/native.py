"""Dynamic physics through MuJoCo's C engine (`mujoco.rollout`) from inside jitted code.

On a CPU, MJX's contact physics runs slower than MuJoCo's own C stepping of the same
model (shared/spec/mjx_pitfalls.md; benchmarks/). This stepper hands a whole batch of
physics states to `mujoco.rollout` through `jax.pure_callback`, so the jitted,
vmapped env keeps its pure `step(state, action)` while the physics runs natively on a
thread pool. The lidar, reward and resets stay in JAX.

The state crosses as mjSTATE_FULLPHYSICS (time, qpos, qvel, act, ...) in two forms: the
float32 view the JAX side reads (the Data fields time, qpos, qvel, act) and the exact float64
state the engine left (`data.userdata`, the float64 bits as uint32 pairs: JAX runs without x64).
A step starts from the exact state where the float32 view is that state rounded (nothing on the JAX
side changed it), else from the float32 view (a reset, a state set by hand). So a chain of control
steps is one float64 MuJoCo run, as a bare `mujoco.rollout` over the whole horizon is, not one
rounded to float32 at every control step (`exact=False` gives that old behaviour): on the biped at
rest the rounding cost the solver 8 % more instructions (1 iteration per mj_step instead of the
converged 0.6, callgrind), which was the gap to the bare peer in benchmarks/biped.py. The solver's
warm start is not carried: every control step starts it cold, as mujoco.rollout does per call
(carrying it measured 0.5 % fewer instructions, and mujoco.rollout cannot return it).

Two backends (`NativeStepper(..., backend=)`):
* "ffi": an XLA FFI custom call (`jax.ffi.ffi_call`) into `_native_ffi.cc`, which steps the batch
  on a persistent pool of C++ threads, each owning an mjData (mujoco issue 2813's request): no
  Python, no GIL and no NumPy copies per step. The library is compiled on first use with the
  system C++ compiler (`$CXX` or g++, -O2) against jax's FFI headers and the mujoco wheel's
  libmujoco, and cached in `$JAXNAV_CACHE_DIR` (default ~/.cache/jaxnav) under a hash of the
  source, the compiler command and the jax/mujoco versions, so it is built once per install.
* "callback": `jax.pure_callback` into `mujoco.rollout` (the first design).
"auto" (the default) is "ffi" where the library builds and loads, else "callback" with one
warning line saying why. Both run the same C calls per env (mj_setState, qacc_warmstart = 0,
then per physics step ctrl and mj_step), so their results are bit-identical (tests/test_native.py).
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import warnings
import weakref
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import rollout

FULLPHYSICS = mujoco.mjtState.mjSTATE_FULLPHYSICS
BACKENDS = ("auto", "ffi", "callback")
FFI_TARGET = "jaxnav_native_step"
_SOURCE = Path(__file__).with_name("_native_ffi.cc")
_lock = threading.Lock()
_lib: ctypes.CDLL | None = None
_lib_error: str | None = None


def _cache_dir() -> Path:
    env = os.environ.get("JAXNAV_CACHE_DIR")
    if env:
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "jaxnav"


def _compile_command(out: Path) -> list[str]:
    mj_dir = Path(mujoco.__file__).parent
    libs = sorted(mj_dir.glob("libmujoco.so*")) or sorted(mj_dir.glob("libmujoco*.dylib"))
    if not libs:
        raise RuntimeError(f"no libmujoco in {mj_dir}")
    cxx = os.environ.get("CXX") or shutil.which("g++") or shutil.which("c++") or shutil.which("clang++")
    if not cxx:
        raise RuntimeError("no C++ compiler (set CXX or install g++)")
    return [cxx, "-O2", "-std=c++17", "-shared", "-fPIC", "-w", f"-I{jax.ffi.include_dir()}",
            f"-I{mj_dir / 'include'}", str(_SOURCE), "-o", str(out), str(libs[-1]),
            f"-Wl,-rpath,{mj_dir}", "-lpthread"]


def library_path() -> Path:
    """Where the FFI library for this source, compiler and jax/mujoco versions is (or will be) cached."""
    cmd = _compile_command(Path("OUT"))
    key = hashlib.sha256("\0".join([_SOURCE.read_text(), *cmd, jax.__version__, mujoco.__version__,
                                     sys.version]).encode()).hexdigest()[:16]
    return _cache_dir() / f"native_ffi-{key}.so"


def build(force: bool = False) -> Path:
    """Compile `_native_ffi.cc` into the cache (once; atomic, so parallel processes may race safely)."""
    path = library_path()
    if path.exists() and not force:
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=path.parent)
    os.close(fd)
    try:
        out = subprocess.run(_compile_command(Path(tmp)), capture_output=True, text=True, timeout=600)
        if out.returncode != 0:
            raise RuntimeError(f"compiler exit {out.returncode}: {out.stderr.strip()[-400:]}")
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return path


def ffi_library() -> ctypes.CDLL | None:
    """The loaded FFI library with its target registered, or None (reason in `ffi_error()`)."""
    global _lib, _lib_error
    with _lock:
        if _lib is not None or _lib_error is not None:
            return _lib
        try:
            if os.environ.get("JAXNAV_NATIVE_FFI", "1") == "0":
                raise RuntimeError("disabled by JAXNAV_NATIVE_FFI=0")
            lib = ctypes.CDLL(str(build()))
            lib.jaxnav_native_create.restype = ctypes.c_int64
            lib.jaxnav_native_create.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_int]
            lib.jaxnav_native_free.argtypes = [ctypes.c_int64]
            lib.jaxnav_native_threads.restype = ctypes.c_int
            jax.ffi.register_ffi_target(FFI_TARGET, jax.ffi.pycapsule(lib.JaxnavNativeStep), platform="cpu")
            _lib = lib
        except Exception as e:  # noqa: BLE001 - any failure means: use the callback
            _lib_error = f"{type(e).__name__}: {e}".splitlines()[0][:300]
        return _lib


def ffi_error() -> str | None:
    return _lib_error


class NativeStepper:
    """`step(state, ctrl)` runs `substeps` mj_step calls per env on a MuJoCo thread pool.

    backend: "auto" (FFI where it builds, else the callback with a warning), "ffi" (raise if the
    library cannot be built or loaded) or "callback". The model is read when the stepper is made
    (the FFI backend copies it into C): change `mj_model` before, not after. With "ffi" the thread
    pool is the process's, started by the first stepper with `nthread` threads (all cores by default).
    exact: `advance` carries the float64 state between calls (default); False restarts every call
    from the float32 view (the older, less exact behaviour).
    """

    def __init__(self, mj_model: mujoco.MjModel, substeps: int, nthread: int | None = None,
                 backend: str = "auto", exact: bool = True):
        if backend not in BACKENDS:
            raise ValueError(f"native backend must be one of {BACKENDS}, got {backend!r}")
        self.model = mj_model
        self.substeps = int(substeps)
        self.exact = bool(exact)
        self.nthread = int(nthread or os.cpu_count() or 1)
        self.nstate = mujoco.mj_stateSize(mj_model, FULLPHYSICS)
        self.nu = mj_model.nu
        self._handle = None
        if backend in ("auto", "ffi"):
            lib = ffi_library()
            if lib is None:
                if backend == "ffi":
                    raise RuntimeError(f"native FFI backend unavailable ({ffi_error()}); use backend='callback'")
                _warn_once(f"jaxnav native physics: FFI custom call unavailable ({ffi_error()}); "
                           "using jax.pure_callback into mujoco.rollout (slower)")
            else:
                msg = ctypes.create_string_buffer(200)
                handle = lib.jaxnav_native_create(mj_model._address, self.nthread, msg, 200)
                if handle < 0:
                    raise RuntimeError(f"native FFI stepper: {msg.value.decode()}")
                self._handle = int(handle)
                weakref.finalize(self, lib.jaxnav_native_free, self._handle)
        self.backend = "ffi" if self._handle is not None else "callback"
        if self.backend == "callback":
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

    def exact_state(self, mj_data: mujoco.MjData) -> np.ndarray:
        """The exact (float64) FULLPHYSICS state of a CPU MjData, as the uint32 bit pairs `advance` carries."""
        vec = np.zeros(self.nstate)
        mujoco.mj_getState(self.model, mj_data, vec, FULLPHYSICS)
        return vec.view(np.uint32).copy()

    def attach(self, data, mj_data: mujoco.MjData):
        """MJX data (the float32 view of `mj_data`) with the exact state of `mj_data` in `userdata`."""
        return data.replace(userdata=jnp.asarray(self.exact_state(mj_data)))

    def advance(self, data, ctrl: jax.Array, sensors: bool = False):
        """`substeps` physics steps of MJX data (made by `attach`) under `ctrl`: the float32 view
        (time, qpos, qvel, act) and the exact state (userdata) move on; `sensors`: sensordata too."""
        exact = data.userdata if self.exact else jnp.zeros(data.userdata.shape, jnp.uint32)
        vec, exact, sens = self.step_exact(self.pack(data), exact, ctrl)
        data = self.unpack(data, vec).replace(userdata=exact)
        return data.replace(sensordata=sens) if sensors else data

    def _host_step(self, state, exact, ctrl):
        state = np.asarray(state, np.float32)
        batch = state.shape[:-1]
        flat = state.reshape(-1, self.nstate)
        full = np.ascontiguousarray(np.asarray(exact, np.uint32).reshape(-1, 2 * self.nstate)).view(np.float64)
        same = np.all(full.astype(np.float32) == flat, axis=-1, keepdims=True)  # as _native_ffi.cc's StepOne
        start = np.ascontiguousarray(np.where(same, full, flat.astype(np.float64)))
        control = np.repeat(np.asarray(ctrl, np.float64).reshape(-1, 1, self.nu), self.substeps, axis=1)
        # the solver's warm start is not part of the state: start each call cold, so a result never
        # depends on which thread's MjData (and which env's last solve) ran it
        warm = np.zeros((flat.shape[0], self.model.nv))
        out, sensors = self._pool.rollout(self.model, self._datas, start, control, nstep=self.substeps,
                                          initial_warmstart=warm)
        last = np.ascontiguousarray(out[:, -1])
        return (last.astype(np.float32).reshape(batch + (self.nstate,)),
                last.view(np.uint32).reshape(batch + (2 * self.nstate,)),
                sensors[:, -1].reshape(batch + (self.model.nsensordata,)).astype(np.float32))

    def _out_shapes(self, state):
        """(next state's float32 view, its exact bits, sensor readings), as both backends return them."""
        return (jax.ShapeDtypeStruct(state.shape, jnp.float32),
                jax.ShapeDtypeStruct(state.shape[:-1] + (2 * self.nstate,), jnp.uint32),
                jax.ShapeDtypeStruct(state.shape[:-1] + (self.model.nsensordata,), jnp.float32))

    def step_exact(self, state: jax.Array, exact: jax.Array, ctrl: jax.Array):
        """(float32 view [.., nstate], exact uint32 bits [.., 2 nstate], sensors [.., nsensordata]) after
        `substeps` mj_step from `exact` where `state` is its float32 rounding, else from `state`."""
        if jnp.shape(exact) != jnp.shape(state)[:-1] + (2 * self.nstate,):
            raise ValueError(f"exact state must have shape {jnp.shape(state)[:-1] + (2 * self.nstate,)} "
                             f"(float64 FULLPHYSICS as uint32 pairs), got {jnp.shape(exact)}")
        state, exact, ctrl = (jnp.asarray(state, jnp.float32), jnp.asarray(exact, jnp.uint32),
                              jnp.asarray(ctrl, jnp.float32))
        if self.backend == "ffi":
            call = jax.ffi.ffi_call(FFI_TARGET, self._out_shapes(state), vmap_method="broadcast_all")
            return call(state, exact, ctrl, handle=np.int64(self._handle), substeps=np.int64(self.substeps))
        return jax.pure_callback(self._host_step, self._out_shapes(state), state, exact, ctrl,
                                 vmap_method="broadcast_all")

    def step_sensors(self, state: jax.Array, ctrl: jax.Array) -> tuple[jax.Array, jax.Array]:
        """`step`, and the sensor readings of the last physics step (as `d.sensordata` after mj_step)."""
        vec, _, sens = self.step_exact(state, jnp.zeros(jnp.shape(state)[:-1] + (2 * self.nstate,), jnp.uint32), ctrl)
        return vec, sens

    def step(self, state: jax.Array, ctrl: jax.Array) -> jax.Array:
        """`substeps` mj_step from the float32 state (no exact state: see `advance`)."""
        return self.step_sensors(state, ctrl)[0]


_warned: set = set()


def _warn_once(message: str) -> None:
    if message not in _warned:
        _warned.add(message)
        warnings.warn(message, RuntimeWarning, stacklevel=3)


def main(argv=None) -> int:
    """`python -m jaxnav.sim.native`: build (or find) the FFI library and print its path."""
    from jaxnav import cli

    p = cli.ArgumentParser(prog="python -m jaxnav.sim.native",
                           description="Build the native physics FFI library (or find it in the cache) and print "
                                       "its path; exit 1 with the reason where it cannot be built. The library "
                                       "is cached in $JAXNAV_CACHE_DIR (default ~/.cache/jaxnav) and every "
                                       "native-physics env builds it on first use anyway.")
    p.parse_args(argv)  # --help prints and exits here, before anything is built
    lib = ffi_library()
    print(library_path() if lib is not None else f"FFI library unavailable: {ffi_error()}")
    return 0 if lib is not None else 1


if __name__ == "__main__":
    sys.exit(main())
