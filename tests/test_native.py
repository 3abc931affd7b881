"""Native physics backends (jaxnav/sim/native.py): the XLA FFI custom call equals the
pure_callback into mujoco.rollout and a plain CPU MuJoCo mj_step loop, bit for bit, on the biped
and on the dynamic TurtleBot; a failed build falls back to the callback with one warning."""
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
    """n states near rest (perturbed qpos/qvel after 0.5 s of settling) and random controls in range."""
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
    return state.astype(np.float32), ctrl.astype(np.float32)


def _mj_step_oracle(m, substeps, state, ctrl):
    """CPU MuJoCo from the float32 state: cold warm start, `substeps` mj_step, back to float32."""
    d = mujoco.MjData(m)
    nstate = state.shape[-1]
    out, sens = np.zeros_like(state), np.zeros((len(state), m.nsensordata), np.float32)
    buf = np.zeros(nstate)
    for i in range(len(state)):
        mujoco.mj_setState(m, d, state[i].astype(np.float64), native.FULLPHYSICS)
        d.qacc_warmstart[:] = 0
        d.ctrl[:] = ctrl[i]
        for _ in range(substeps):
            mujoco.mj_step(m, d)
        mujoco.mj_getState(m, d, buf, native.FULLPHYSICS)
        out[i], sens[i] = buf, d.sensordata
    return out, sens


@pytest.mark.skipif(not HAVE_CXX, reason="no C++ compiler: the FFI backend cannot be built here")
def test_ffi_equals_callback_and_mj_step(model):
    name, m, substeps = model
    ffi = native.NativeStepper(m, substeps, backend="ffi")
    cb = native.NativeStepper(m, substeps, backend="callback")
    assert ffi.backend == "ffi" and cb.backend == "callback"
    state, ctrl = _start_states(m, 6, seed=1)
    run_ffi = jax.jit(jax.vmap(ffi.step_sensors))
    run_cb = jax.jit(jax.vmap(cb.step_sensors))
    x_ffi = x_cb = x_mj = state
    for _ in range(3):  # three chained control steps
        (x_ffi, s_ffi), (x_cb, s_cb) = jax.device_get(run_ffi(x_ffi, ctrl)), jax.device_get(run_cb(x_cb, ctrl))
        x_mj, s_mj = _mj_step_oracle(m, substeps, x_mj, ctrl)
        np.testing.assert_array_equal(x_ffi, x_cb, err_msg=name)
        np.testing.assert_array_equal(s_ffi, s_cb, err_msg=name)
        np.testing.assert_array_equal(x_ffi, x_mj, err_msg=name)
        np.testing.assert_array_equal(s_ffi, s_mj, err_msg=name)
    assert np.abs(x_ffi - state).max() > 1e-3  # it moved: the comparison is not of untouched inputs
    # `step` (state only), unbatched and with two batch axes, gives the same states
    one = jax.jit(ffi.step)(jnp.asarray(state[0]), jnp.asarray(ctrl[0]))
    np.testing.assert_array_equal(np.asarray(one), np.asarray(run_ffi(state, ctrl)[0])[0])
    two = jax.jit(jax.vmap(jax.vmap(ffi.step)))(state.reshape(2, 3, -1), ctrl.reshape(2, 3, -1))
    np.testing.assert_array_equal(np.asarray(two).reshape(6, -1), np.asarray(run_cb(state, ctrl)[0]))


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
