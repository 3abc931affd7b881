"""Native physics backends (jaxnav/sim/native.py): the XLA FFI custom call equals the
pure_callback into mujoco.rollout and a plain CPU MuJoCo mj_step loop, bit for bit, on the biped
and on the dynamic TurtleBot, both for the exact float64 state carried between control steps and
for the float32 view; a failed build falls back to the callback with one warning."""
import os
import shutil
import warnings

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import jaxnav
from jaxnav.sim import native

HAVE_CXX = bool(os.environ.get("CXX") or shutil.which("g++") or shutil.which("c++") or shutil.which("clang++"))


@pytest.fixture(scope="module", params=["biped", "turtlebot"])
def model(request):
    if request.param == "biped":
        env = jaxnav.make("biped", physics="native")
    else:
        env = jaxnav.make("corridor", mode="dynamic", physics="native")
    return request.param, env.mj_model, env.config.substeps


def _start_states(m, n, seed):
    """n float64 states near rest (perturbed qpos/qvel after 0.5 s of settling) and random controls in range."""
    d = mujoco.MjData(m)
    for _ in range(100):
        mujoco.mj_step(m, d)
    nstate = mujoco.mj_stateSize(m, native.FULLPHYSICS)
    s0 = np.zeros(nstate)
    mujoco.mj_getState(m, d, s0, native.FULLPHYSICS)
    rng = np.random.default_rng(seed)
    state = np.tile(s0, (n, 1))
    state[:, 1 + 7:1 + m.nq] += rng.normal(0, 0.02, (n, m.nq - 7)) if m.nq > 7 else 0.0
    state[:, 1 + m.nq:1 + m.nq + m.nv] += rng.normal(0, 0.2, (n, m.nv))
    lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
    lim = m.actuator_ctrllimited.astype(bool)
    ctrl = rng.uniform(-1, 1, (n, m.nu)) * np.where(lim, (hi - lo) / 2, 1.0) + np.where(lim, (hi + lo) / 2, 0.0)
    return state, ctrl.astype(np.float32)


def _mj_step_oracle(m, substeps, state, ctrl):
    """CPU MuJoCo from float64 states: cold warm start, `substeps` mj_step, the float64 state read back."""
    d = mujoco.MjData(m)
    out, sens = np.zeros_like(state, np.float64), np.zeros((len(state), m.nsensordata), np.float32)
    for i in range(len(state)):
        mujoco.mj_setState(m, d, np.asarray(state[i], np.float64), native.FULLPHYSICS)
        d.qacc_warmstart[:] = 0
        d.ctrl[:] = ctrl[i]
        for _ in range(substeps):
            mujoco.mj_step(m, d)
        mujoco.mj_getState(m, d, out[i], native.FULLPHYSICS)
        sens[i] = d.sensordata
    return out, sens


bits = lambda x: np.ascontiguousarray(x, np.float64).view(np.uint32)   # noqa: E731
f64 = lambda b: np.ascontiguousarray(b, np.uint32).view(np.float64)    # noqa: E731


@pytest.mark.skipif(not HAVE_CXX, reason="no C++ compiler: the FFI backend cannot be built here")
def test_ffi_equals_callback_and_mj_step(model):
    name, m, substeps = model
    ffi = native.NativeStepper(m, substeps, backend="ffi")
    cb = native.NativeStepper(m, substeps, backend="callback")
    assert ffi.backend == "ffi" and cb.backend == "callback"
    state, ctrl = _start_states(m, 6, seed=1)
    run_ffi = jax.jit(jax.vmap(ffi.step_exact))
    run_cb = jax.jit(jax.vmap(cb.step_exact))
    # the exact state: three chained control steps are one float64 mj_step run (cold solver start each)
    x_ffi = x_cb = state.astype(np.float32)
    e_ffi = e_cb = bits(state)
    x_mj = state
    for _ in range(3):
        (x_ffi, e_ffi, s_ffi), (x_cb, e_cb, s_cb) = jax.device_get((run_ffi(x_ffi, e_ffi, ctrl),
                                                                   run_cb(x_cb, e_cb, ctrl)))
        x_mj, s_mj = _mj_step_oracle(m, substeps, x_mj, ctrl)
        for got_x, got_e, got_s in ((x_ffi, e_ffi, s_ffi), (x_cb, e_cb, s_cb)):
            np.testing.assert_array_equal(f64(got_e), x_mj, err_msg=name)
            np.testing.assert_array_equal(got_x, x_mj.astype(np.float32), err_msg=name)
            np.testing.assert_array_equal(got_s, s_mj, err_msg=name)
    assert np.abs(x_mj - state).max() > 1e-3  # it moved: the comparison is not of untouched inputs
    # a float32 view changed on the JAX side (env 0: a reset, a state set by hand) is where that env starts
    changed = x_ffi.copy()
    changed[0, -1] += 0.25
    want, _ = _mj_step_oracle(m, substeps, np.concatenate([changed[:1].astype(np.float64), f64(e_ffi)[1:]]), ctrl)
    for run in (run_ffi, run_cb):
        got = f64(np.asarray(run(changed, e_ffi, ctrl)[1]))
        np.testing.assert_array_equal(got, want, err_msg=name)
    # the float32 view alone (`step`: every call from the rounded state) is a different run
    x32, _ = _mj_step_oracle(m, substeps, x_ffi.astype(np.float64), ctrl)
    assert not np.array_equal(x32, _mj_step_oracle(m, substeps, f64(e_ffi), ctrl)[0])
    np.testing.assert_array_equal(np.asarray(jax.jit(jax.vmap(ffi.step))(x_ffi, ctrl)), x32.astype(np.float32))
    np.testing.assert_array_equal(np.asarray(jax.jit(jax.vmap(cb.step))(x_ffi, ctrl)), x32.astype(np.float32))
    # unbatched and with two batch axes, the same states
    one = jax.jit(ffi.step_exact)(jnp.asarray(x_ffi[0]), jnp.asarray(e_ffi[0]), jnp.asarray(ctrl[0]))
    np.testing.assert_array_equal(np.asarray(one[1]), np.asarray(run_cb(x_ffi, e_ffi, ctrl)[1])[0])
    two = jax.jit(jax.vmap(jax.vmap(ffi.step_exact)))(x_ffi.reshape(2, 3, -1), e_ffi.reshape(2, 3, -1),
                                                      ctrl.reshape(2, 3, -1))
    np.testing.assert_array_equal(np.asarray(two[1]).reshape(6, -1), np.asarray(run_cb(x_ffi, e_ffi, ctrl)[1]))
    with pytest.raises(ValueError, match="exact state must have shape"):
        ffi.step_exact(x_ffi, e_ffi[:, :3], ctrl)


def test_failed_build_falls_back_to_the_callback_with_one_warning(monkeypatch):
    m = jaxnav.make("biped").mj_model
    monkeypatch.setattr(native, "_lib", None)
    monkeypatch.setattr(native, "_lib_error", None)
    monkeypatch.setattr(native, "_warned", set())

    def broken(force=False):
        raise RuntimeError("compiler exit 1: no such header")
    monkeypatch.setattr(native, "build", broken)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        a = native.NativeStepper(m, 10)
        b = native.NativeStepper(m, 10, backend="auto")
    assert a.backend == b.backend == "callback"
    msgs = [str(w.message) for w in caught if "FFI" in str(w.message)]
    assert len(msgs) == 1 and "no such header" in msgs[0] and "pure_callback" in msgs[0]
    with pytest.raises(RuntimeError, match="no such header"):
        native.NativeStepper(m, 10, backend="ffi")
    with pytest.raises(ValueError, match="native backend"):
        native.NativeStepper(m, 10, backend="cuda")
    with pytest.raises(ValueError, match="native_backend"):
        jaxnav.make("biped", physics="native", native_backend="fast")
