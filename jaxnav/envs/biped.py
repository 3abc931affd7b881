"""Balance of a SARAH-like biped through a pattern generator: the DDPG study's task (sarah_biped.md).

The robot is `models/robots/sarah.xml` (its comments give every dimension, mass, gain and
limit against the spec). The agent does not drive joints: its 3 actions set the targets of
a central pattern generator (`jaxnav.sim.cpg`: frequency F, amplitude A, hip offset O, each
converging critically damped), whose 6 joint targets go to the robot's position servos.

Observation (16 values, the study's)::

    [0:3]   IMU accelerometer of the central body (m/s^2, site frame; reads +g on z at rest)
    [3:6]   IMU gyro (rad/s)
    [6:10]  foot force magnitudes / 10 (N / 10): LF, LB, RF, RB (touch sensors on the pads)
    [10:16] joint readings: L / R abduction angle, L / R hip pitch angle (rad), L / R leg length (m)

Action: 3 values in [-1, 1] -> CPG targets (F*, A*, O*) (see `jaxnav.sim.cpg`).

Ankles (`ankles=True`, a model extension, not the study's robot): `models/robots/sarah_ankles.xml`,
an actuated ankle pitch joint per foot; a 4th action sets both ankles' servo target directly,
`ankle_max * a[3]` rad (no pattern generator between, so feedback through it acts within a control
step), and the observation gains the L / R ankle angles ([16:18], 18 values). a[3] = 0 holds the
feet at right angles to the legs: the zero action still stands.

Reward (the study's, as coded; T = simulated time of this episode after the step, F = the
CPG's current frequency)::

    c = 2 ** (-(F - 3) ** 2)
    T < 2:       c + 1e-6
    T > 5:       T / 3000 if F < 0.5 else c * T / 3000
    otherwise:   c * T / 30

and 0 on the step that leaves the alive band. Alive while the central body's origin
satisfies 0.85 < z < 1.0, |x - x0| < 0.5, |y - y0| < 0.5 (x0, y0: the start). T is this
episode's own time (the original read the previous episode's time on its first step; not
copied). At the default 50 ms step (CoppeliaSim's default; 20 steps/s is also the study's
measured real-time speed) a 3000-step episode lasts 150 s and the most reward possible is
121 (F = 3 Hz throughout); standing still (F < 0.5 Hz) and surviving earns 75.

Pushes: a horizontal force along world x on the central body, `push_magnitude` N for
`push_duration` s every `push_period` s from `push_start` s on, alternating in direction
(the first direction random per episode). `push_randomization` r draws each push's
magnitude from U[1 - r, 1 + r] x push_magnitude and the first push's time from
push_start + U[0, r] x push_period.

Physics (`physics=`): "mjx" (pure JAX, default) or "native" (MuJoCo C, `jaxnav.sim.native`: much
faster on a CPU; `native_backend=` "auto" = an XLA FFI custom call where it builds, else
`jax.pure_callback` into mujoco.rollout; "ffi" or "callback" to choose). Both step the same MJCF
with `substeps` = control_dt / 5 ms physics steps per control step and read the sensors
after the last one (MuJoCo's `sensordata` after `mj_step`). Native physics carries the exact
float64 state between control steps (in `pipeline_state.userdata`; the float32 fields are its
view), so an episode is one float64 MuJoCo run; `native_exact=False` restarts every control step
from the float32 fields instead (the older, less exact behaviour).

Outcomes (`BALANCE`): fell (metric `fall`), otherwise survived (the goal).
Reward "shaped" (training only): the study's plus `alive_bonus` per step alive, minus `posture_weight`
x `posture_distance` (how near the central body is to a fall: excursion, height drop, speed, each in
[0, 1]).

`state.pipeline_state` is the MJX data; `state.info` holds the CPG state (`cpg_params`,
`cpg_rates`, `cpg_phase`), `step_count`, the push schedule's draws, `terminated`,
`truncated`, `rng`; `state.metrics` holds `fall`, `com_z` (central body height), `push`
(N applied this step), `freq`, `amp`, `offset` and the four foot forces.
"""
from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from brax.envs.base import State
from mujoco import mjx

from jaxnav import spaces
from jaxnav.envs import keys
from jaxnav.envs.base import BALANCE, JaxnavEnv
from jaxnav.sim import cpg, mjcf, native

PHYSICS = ("mjx", "native")
REWARDS = ("study", "shaped")
PHYSICS_DT = 0.005  # models/robots/sarah.xml's timestep
FORCE_SENSORS = ("LF", "LB", "RF", "RB")


@dataclasses.dataclass(frozen=True)
class BipedConfig:
    model: str = "sarah"                  # models/robots/<model>.xml or a path to an MJCF file
    physics: str = "mjx"                  # "mjx" or "native" (MuJoCo C via mujoco.rollout)
    native_backend: str = "auto"          # physics="native": "auto" (FFI if it builds), "ffi" or "callback"
    native_exact: bool = True             # physics="native": carry the float64 state between control steps
    control_dt: float = 0.05              # s per step (10 physics steps of 5 ms)
    episode_length: int = 3000            # the study's test cap (applied by the training wrapper)
    # alive band of the central body (the study's)
    z_min: float = 0.85
    z_max: float = 1.0
    xy_max: float = 0.5
    # pushes
    push_magnitude: float = 20.0          # N (0: no pushes); standing still survives 20 N, not 25 (docs/biped.md)
    push_duration: float = 0.2            # s
    push_period: float = 5.0              # s between push starts
    push_start: float = 3.0               # s: the first push (after the study's 2-5 s ramp of the reward)
    push_randomization: float = 0.25      # r: magnitude x U[1 - r, 1 + r], first push + U[0, r] x period
    # reward: "study" (as coded) or "shaped" (the study's plus alive_bonus per step, for learning)
    reward: str = "study"
    alive_bonus: float = 0.0
    # "shaped" only: minus posture_weight x the mean of three distances to a fall, each in [0, 1]: the
    # central body's horizontal excursion over xy_max, its height drop below the standing height over the
    # band below it (to z_min), its horizontal speed over posture_speed (m/s). A dense signal of what
    # leads to a fall, which the alive bonus pays only when the fall comes; 0: off
    posture_weight: float = 0.0
    posture_speed: float = 0.5
    cpg: cpg.CPGConfig = cpg.CPGConfig()
    # the ankle extension (not the study's robot): model "sarah" becomes "sarah_ankles", a 4th
    # action drives both ankle servos' target directly to ankle_max * a[3] rad, 18 observations
    ankles: bool = False
    ankle_max: float = 0.3

    def __post_init__(self):
        if not isinstance(self.ankles, bool):
            raise ValueError(f"ankles={self.ankles!r} is not valid: use True or False")
        if not 0 < self.ankle_max <= 0.5:
            raise ValueError(f"ankle_max must be in (0, 0.5] rad (the ankle's range), got {self.ankle_max}")
        if self.physics not in PHYSICS:
            raise ValueError(f"physics={self.physics!r} is not valid: use one of {list(PHYSICS)}")
        if not isinstance(self.native_exact, bool):
            raise ValueError(f"native_exact={self.native_exact!r} is not valid: use True or False")
        if self.native_backend not in native.BACKENDS:
            raise ValueError(f"native_backend={self.native_backend!r} is not valid: use one of {list(native.BACKENDS)}")
        if self.reward not in REWARDS:
            raise ValueError(f"reward={self.reward!r} is not valid: use one of {list(REWARDS)}")
        if int(self.episode_length) < 1:
            raise ValueError(f"episode_length must be >= 1, got {self.episode_length}")
        n = self.control_dt / PHYSICS_DT
        if not self.control_dt > 0 or abs(n - round(n)) > 1e-6:
            raise ValueError(f"control_dt must be a positive multiple of the {PHYSICS_DT} s physics step, "
                             f"got {self.control_dt}")
        if not self.posture_speed > 0:
            raise ValueError(f"posture_speed must be > 0, got {self.posture_speed}")
        for name in ("push_magnitude", "push_duration", "push_start", "alive_bonus", "posture_weight"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not self.push_period > 0:
            raise ValueError(f"push_period must be > 0, got {self.push_period}")
        if not 0 <= self.push_randomization <= 1:
            raise ValueError(f"push_randomization must be in [0, 1], got {self.push_randomization}")
        if not self.z_min < self.z_max:
            raise ValueError(f"need z_min < z_max, got {self.z_min}, {self.z_max}")
        if not isinstance(self.cpg, cpg.CPGConfig):
            raise ValueError(f"cpg must be a jaxnav.sim.cpg.CPGConfig, got {self.cpg!r}")

    @property
    def substeps(self) -> int:
        return int(round(self.control_dt / PHYSICS_DT))

    @property
    def model_name(self) -> str:
        """The MJCF to load: "sarah_ankles" for the default model with `ankles`."""
        return "sarah_ankles" if self.ankles and self.model == "sarah" else self.model

    @property
    def action_size(self) -> int:
        return 4 if self.ankles else 3

    @property
    def observation_size(self) -> int:
        return 18 if self.ankles else 16


def model_path(model: str):
    return mjcf.robot_file(model) if not str(model).endswith(".xml") else model


def load_model(model: str = "sarah") -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(model_path(model)))


def study_reward(t, freq):
    """The study's reward for simulated episode time t (s, after the step) and CPG frequency (Hz)."""
    c = 2.0 ** (-jnp.square(freq - 3.0))
    late = jnp.where(freq < 0.5, t / 3000.0, c * t / 3000.0)
    return jnp.where(t < 2.0, c + 1e-6, jnp.where(t > 5.0, late, c * t / 30.0))


def alive(qpos, start_xy, cfg: BipedConfig):
    z = qpos[2]
    return (z > cfg.z_min) & (z < cfg.z_max) & (jnp.abs(qpos[0] - start_xy[0]) < cfg.xy_max) \
        & (jnp.abs(qpos[1] - start_xy[1]) < cfg.xy_max)


def _hash32(x):
    x = x ^ (x >> 16)
    x = x * jnp.uint32(0x7FEB352D)
    x = x ^ (x >> 15)
    x = x * jnp.uint32(0x846CA68B)
    return x ^ (x >> 16)


def _uniform(seed, k):
    """U[0, 1) from a uint32 seed and an integer index (a counter-based hash)."""
    bits = _hash32(seed ^ _hash32(jnp.asarray(k).astype(jnp.uint32) * jnp.uint32(0x9E3779B9) + jnp.uint32(1)))
    return (bits >> 8).astype(jnp.float32) * np.float32(2.0 ** -24)


def push_force(t, seed, first_sign, first_time, cfg: BipedConfig):
    """Force (N, along world x) of the push schedule at time t (s, start of the step)."""
    rel = t - first_time
    k = jnp.floor(rel / cfg.push_period)
    active = (rel >= 0) & (rel - k * cfg.push_period < cfg.push_duration - 1e-6)
    sign = first_sign * jnp.where(jnp.mod(k, 2.0) == 0, 1.0, -1.0)
    r = cfg.push_randomization
    scale = 1.0 + r * (2.0 * _uniform(seed, jnp.maximum(k, 0.0).astype(jnp.int32)) - 1.0)
    return jnp.where(active, sign * scale * cfg.push_magnitude, 0.0)


class BipedEnv(JaxnavEnv):
    """One SARAH-like biped on a floor. Pure `reset` / `step`; batch with `jax.vmap` or wrappers."""

    outcomes = BALANCE

    def __init__(self, config: BipedConfig | None = None):
        self.config = cfg = config if config is not None else BipedConfig()
        self.mj_model = load_model(cfg.model_name)
        self.mj_model.opt.timestep = PHYSICS_DT
        m = self.mj_model
        self._sensor = {m.sensor(i).name: (int(m.sensor_adr[i]), int(m.sensor_dim[i])) for i in range(m.nsensor)}
        for name in ("accelerometer", "gyro", *FORCE_SENSORS):
            if name not in self._sensor:
                raise ValueError(f"biped model {cfg.model!r} has no sensor {name!r}")
        joints = ("left_abduction", "right_abduction", "left_hip", "right_hip", "left_leg", "right_leg")
        if cfg.ankles:
            names = [m.joint(i).name for i in range(m.njnt)]
            if "left_ankle" not in names or "right_ankle" not in names:
                raise ValueError(f"ankles=True needs a model with joints left_ankle and right_ankle: "
                                 f"{cfg.model_name!r} has none")
            joints += ("left_ankle", "right_ankle")
        self._joint_qpos = np.array([m.jnt_qposadr[m.joint(n).id] for n in joints])
        nominal = [m.numeric(i).data[0] for i in range(m.nnumeric) if m.numeric(i).name == "leg_length_nominal"]
        self.leg_nominal = float(nominal[0]) if nominal else 0.0
        self._push_act = m.actuator("push_x").id
        self._mjx_model = mjx.put_model(m)
        self._native = native.NativeStepper(m, cfg.substeps, backend=cfg.native_backend, exact=cfg.native_exact) \
            if cfg.physics == "native" else None
        self._data0 = self._start_data()
        self._start_xy = np.asarray(self._data0.qpos[:2])
        self._z_stand = float(self._data0.qpos[2])

    # ------------------------------------------------------------------ brax API
    @property
    def observation_space(self) -> spaces.Box:
        return spaces.Box(-math.inf, math.inf, (self.config.observation_size,))

    @property
    def action_space(self) -> spaces.Box:
        return spaces.Box(-1.0, 1.0, (self.config.action_size,))

    @property
    def backend(self) -> str:
        return "mjx" if self._native is None else "native"

    @property
    def dt(self) -> float:
        return self.config.control_dt

    @property
    def episode_length(self) -> int:
        return int(self.config.episode_length)

    def observation(self, data) -> jax.Array:
        s = data.sensordata
        acc, gyro = self._read(s, "accelerometer"), self._read(s, "gyro")
        forces = jnp.concatenate([self._read(s, n) for n in FORCE_SENSORS]) / 10.0
        joints = data.qpos[self._joint_qpos]
        joints = joints.at[4:6].add(self.leg_nominal)
        return jnp.concatenate([acc, gyro, forces, joints]).astype(jnp.float32)

    def foot_forces(self, data) -> jax.Array:
        """[4] LF, LB, RF, RB normal forces (N)."""
        return jnp.concatenate([self._read(data.sensordata, n) for n in FORCE_SENSORS])

    def reset(self, rng: jax.Array) -> State:
        cfg = self.config
        k_next, k_push = jax.random.split(rng)
        u = jax.random.uniform(k_push, (2,))
        seed = jax.random.bits(k_push, (), jnp.uint32)
        first_sign = jnp.where(u[0] < 0.5, 1.0, -1.0)
        first_time = cfg.push_start + cfg.push_randomization * cfg.push_period * u[1]
        data = self._data0
        zero = jnp.zeros(())
        st = cpg.init()
        info = {"cpg_params": st.params, "cpg_rates": st.rates, "cpg_phase": st.phase,
                "step_count": jnp.zeros((), jnp.int32), "push_seed": seed, "push_sign": first_sign,
                "push_time": first_time, keys.RNG: k_next, keys.TERMINATED: zero, keys.TRUNCATED: zero}
        forces = self.foot_forces(data)
        metrics = {"fall": zero, "com_z": data.qpos[2], "push": zero, "freq": zero, "amp": zero, "offset": zero,
                   **{f"force_{n}": forces[i] for i, n in enumerate(FORCE_SENSORS)}}
        return State(pipeline_state=data, obs=self.observation(data), reward=zero, done=zero, metrics=metrics,
                     info=info)

    def step(self, state: State, action: jax.Array) -> State:
        cfg = self.config
        if jnp.shape(action)[-1:] != (cfg.action_size,):
            what = "CPG (frequency, amplitude, offset)" + (", ankle" if cfg.ankles else "")
            raise ValueError(f"action must have shape ({cfg.action_size},) = {what} in [-1, 1], "
                             f"got {jnp.shape(action)}")
        info = state.info
        st = cpg.step(cfg.cpg, cpg.CPGState(info["cpg_params"], info["cpg_rates"], info["cpg_phase"]),
                      action[:3], cfg.control_dt)
        t0 = info["step_count"].astype(jnp.float32) * cfg.control_dt
        push = push_force(t0, info["push_seed"], info["push_sign"], info["push_time"], cfg) \
            if cfg.push_magnitude > 0 else jnp.zeros(())
        parts = [cpg.joint_targets(cfg.cpg, st)]
        if cfg.ankles:  # both ankles' target, straight from the action (no pattern generator)
            parts.append(jnp.full(2, cfg.ankle_max) * jnp.clip(action[3], -1.0, 1.0))
        ctrl = jnp.concatenate(parts + [push[None]])
        data = self.physics_step(state.pipeline_state, ctrl)
        step_count = info["step_count"] + 1
        t = step_count.astype(jnp.float32) * cfg.control_dt  # this episode's own time
        ok = alive(data.qpos, self._start_xy, cfg)
        freq = st.params[0]
        reward = study_reward(t, freq)
        if cfg.reward == "shaped":
            reward = reward + cfg.alive_bonus
            if cfg.posture_weight > 0:
                reward = reward - cfg.posture_weight * self.posture_distance(data)
        reward = jnp.where(ok, reward, 0.0)
        fall = (~ok).astype(jnp.float32)
        forces = self.foot_forces(data)
        new_info = dict(info, cpg_params=st.params, cpg_rates=st.rates, cpg_phase=st.phase, step_count=step_count,
                        **{keys.TERMINATED: fall, keys.TRUNCATED: jnp.zeros(())})
        metrics = dict(state.metrics, fall=fall, com_z=data.qpos[2], push=push, freq=freq, amp=st.params[1],
                       offset=st.params[2], **{f"force_{n}": forces[i] for i, n in enumerate(FORCE_SENSORS)})
        return state.replace(pipeline_state=data, obs=self.observation(data), reward=reward, done=fall,
                             metrics=metrics, info=new_info)

    # ------------------------------------------------------------------ helpers
    def posture_distance(self, data):
        """The shaped reward's distance to a fall, in [0, 1]: the mean of the central body's horizontal
        excursion / xy_max, its height drop below standing / (standing - z_min) and its horizontal speed
        / posture_speed, each clipped to [0, 1]."""
        cfg = self.config
        q, qd = data.qpos, data.qvel
        dx = jnp.hypot(q[0] - self._start_xy[0], q[1] - self._start_xy[1]) / cfg.xy_max
        drop = (self._z_stand - q[2]) / (self._z_stand - cfg.z_min)
        speed = jnp.hypot(qd[0], qd[1]) / cfg.posture_speed
        return jnp.mean(jnp.clip(jnp.stack([dx, drop, speed]), 0.0, 1.0))

    def physics_step(self, data, ctrl):
        """`substeps` physics steps under `ctrl` (6 joint targets, 2 ankle targets with `ankles`, the push force)."""
        data = data.replace(ctrl=ctrl.astype(data.ctrl.dtype))
        if self._native is not None:  # userdata: the exact float64 state (jaxnav.sim.native)
            return self._native.advance(data, data.ctrl, sensors=True)
        return jax.lax.fori_loop(0, self.config.substeps, lambda _, d: mjx.step(self._mjx_model, d), data)

    def reset_fields(self):
        if self._native is not None:  # the C engine's own data never reaches the JAX side
            return ("qpos", "qvel", "act", "time", "ctrl", "sensordata", "userdata")
        return None

    def position(self, state):
        return state.pipeline_state.qpos[:2]

    def _read(self, sensordata, name):
        adr, dim = self._sensor[name]
        return sensordata[adr:adr + dim]

    def _start_data(self):
        """Standing at rest: 2 s of CPU MuJoCo with the servos at zero, from the model's pose."""
        m = self.mj_model
        d = mujoco.MjData(m)
        for _ in range(int(2.0 / m.opt.timestep)):
            mujoco.mj_step(m, d)
        d.time = 0.0
        mujoco.mj_forward(m, d)
        data = mjx.put_data(m, d)
        data = jax.tree.map(lambda a: a.astype(jnp.float32) if a.dtype == jnp.float64 else a, data)
        return data if self._native is None else self._native.attach(data, d)


# ---------------------------------------------------------------------- balance metrics
# Recovered after a push: once the push has ended, the central body's horizontal speed and pitch
# rate are back under these (the standing robot at rest reads 0 and 0).
RECOVER_SPEED = 0.05      # m/s, |vx| of the central body
RECOVER_PITCH_RATE = 0.25  # rad/s, |wy| of the central body (gyro y)


def metrics_init(n: int) -> dict:
    """The running balance metrics of n episodes (see `metrics_update`)."""
    z = jnp.zeros(n)
    return {"steps": z, "z_min": jnp.full(n, jnp.inf), "z_sum": z, "x_max": z, "pushes": z,
            "recovered": z, "recover_sum": z, "recover_max": z, "recover_start": jnp.full(n, -1.0),
            "push_prev": z}


def metrics_update(m: dict, alive, step, z, dx, vx, wy, push) -> dict:
    """Fold one step (index `step`, 0-based) of n episodes into the running metrics.

    alive: 1 where the episode was alive before this step (the step that falls counts); z: the central body's
    height (m); dx: its horizontal distance from the start (m); vx: its horizontal speed along the
    push (m/s); wy: its pitch rate (rad/s); push: the force applied in this step (N). A push starts
    on a step whose push is non-zero after one without; it is recovered on the first later step
    where the push is off and |vx| < RECOVER_SPEED and |wy| < RECOVER_PITCH_RATE; the recovery time
    runs from the push's first step to that step (both counted, in steps). A push still unrecovered
    when the next one starts or the episode ends counts as not recovered."""
    a = alive > 0
    on = jnp.abs(push) > 0
    start = a & on & (m["push_prev"] == 0)
    settled = a & ~on & (m["recover_start"] >= 0) & (jnp.abs(vx) < RECOVER_SPEED) \
        & (jnp.abs(wy) < RECOVER_PITCH_RATE)
    took = step - m["recover_start"] + 1.0
    rec_start = jnp.where(settled, -1.0, m["recover_start"])
    rec_start = jnp.where(start, jnp.asarray(step, jnp.float32), rec_start)
    return {
        "steps": m["steps"] + a,
        "z_min": jnp.where(a, jnp.minimum(m["z_min"], z), m["z_min"]),
        "z_sum": m["z_sum"] + jnp.where(a, z, 0.0),
        "x_max": jnp.where(a, jnp.maximum(m["x_max"], jnp.abs(dx)), m["x_max"]),
        "pushes": m["pushes"] + start,
        "recovered": m["recovered"] + settled,
        "recover_sum": m["recover_sum"] + jnp.where(settled, took, 0.0),
        "recover_max": jnp.where(settled, jnp.maximum(m["recover_max"], took), m["recover_max"]),
        "recover_start": rec_start,
        "push_prev": jnp.where(a, on.astype(jnp.float32), m["push_prev"]),
    }


def metrics_summary(m: dict, dt: float) -> dict:
    """Per-episode lists of the balance metrics in SI units (numpy in, plain floats out)."""
    m = {k: np.asarray(v, np.float64) for k, v in m.items()}
    steps = np.maximum(m["steps"], 1.0)
    rec = m["recovered"]
    mean_rec = np.where(rec > 0, m["recover_sum"] / np.maximum(rec, 1.0) * dt, np.nan)
    r = lambda xs, k=4: [round(float(x), k) if np.isfinite(x) else None for x in xs]  # noqa: E731
    return {"z_min": r(np.where(m["steps"] > 0, m["z_min"], np.nan)), "z_mean": r(m["z_sum"] / steps),
            "x_max": r(m["x_max"]), "pushes": [int(x) for x in m["pushes"]],
            "pushes_recovered": [int(x) for x in rec], "recover_mean_s": r(mean_rec, 3),
            "recover_max_s": r(np.where(rec > 0, m["recover_max"] * dt, np.nan), 3)}
