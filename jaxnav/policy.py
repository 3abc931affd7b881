"""A trained navigation policy in NumPy alone: `load(path)` -> `policy(obs) -> (v, w)`.

For the robot's own computer: importing this module imports no JAX (nor MuJoCo). A policy
file is what `python -m jaxnav.export RUN_DIR --out policy.npz` writes (`jaxnav.export`):
an .npz of the network's arrays plus a JSON header (`Policy.meta`) with

* `format_version` (`FORMAT_VERSION`), `env`, `env_overrides`, `robot`, `algo`, `control_dt`;
* `observation`: how the env builds its observation (`kind` "nav": ranges / range_max,
  distance, angle to the target, last linear and angular command; `kind` "robotis": ranges in
  metres, heading and distance rounded to 0.01, and in stages 2-4 the minimum range and its
  beam index), the beam angles (rad, `base_scan` frame, in observation order), range_min,
  range_max;
* `network`: an MLP (activation, output activation, LayerNorm, quantile heads), the input
  transform the learner applies (observation normaliser statistics, `angle_inputs` fed as
  (cos, sin));
* `action`: "continuous" (angular = a[0] * max_angular_cmd, linear = (a[1] + 1) / 2 *
  max_linear_cmd, then the robot's limits) or "discrete" (a table of (v, w) rows, argmax of Q);
* `safety`: the collision distance and the arrival distance (m) the env ends an episode at.

Shipped policies load by name: `load("corridor")` (`names()` lists them, `jaxnav/policies/`).
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

FORMAT_VERSION = 1
POLICY_DIR = Path(__file__).resolve().parent / "policies"
LN_EPS = 1e-5          # jaxnav.networks.layer_norm
NORM_CLIP = 10.0       # jaxnav.networks.normalize


class PolicyFileError(ValueError):
    """A policy file that is missing, unreadable or of another format version."""


def names() -> list[str]:
    """The policies shipped with the package (`load(name)`)."""
    return sorted(p.stem for p in POLICY_DIR.glob("*.npz")) if POLICY_DIR.is_dir() else []


def _relu(x):
    return np.maximum(x, 0.0)


_ACT = {"relu": _relu, "tanh": np.tanh, "linear": lambda x: x,
        "sigmoid": lambda x: 1.0 / (1.0 + np.exp(-x)), "elu": lambda x: np.where(x > 0, x, np.expm1(x))}


class Policy:
    """`policy(obs)` -> (v m/s, w rad/s) for one observation (floats) or a batch [N, D] (arrays)."""

    def __init__(self, meta: dict, arrays: dict, source: str = ""):
        self.meta, self.source = meta, source
        net = meta["network"]
        self._act = _ACT[net["activation"]]
        self._final = _ACT[net["final_activation"]]
        self._heads = int(net.get("heads", 1))
        self.layers = []
        for i in range(int(net["layers"])):
            layer = {"w": arrays[f"layer{i}_w"].astype(np.float32), "b": arrays[f"layer{i}_b"].astype(np.float32)}
            if f"layer{i}_ln_scale" in arrays:
                layer["ln"] = (arrays[f"layer{i}_ln_scale"].astype(np.float32),
                               arrays[f"layer{i}_ln_bias"].astype(np.float32))
            self.layers.append(layer)
        self._norm = ((arrays["norm_mean"].astype(np.float32), arrays["norm_std"].astype(np.float32))
                      if "norm_mean" in arrays else None)
        self._angles = [int(i) for i in net.get("angle_inputs", ())]
        self.obs_size = int(meta["observation"]["size"])
        keep = [i for i in range(self.obs_size) if i not in self._angles]
        self._keep = np.asarray(keep, np.int64)
        act = meta["action"]
        self.discrete = act["type"] == "discrete"
        self.table = arrays["action_table"].astype(np.float32) if self.discrete else None
        self.beam_angles = arrays["beam_angles"].astype(np.float64)

    # ---------------------------------------------------------------- description
    @property
    def observation(self) -> dict:
        return self.meta["observation"]

    @property
    def control_dt(self) -> float:
        return float(self.meta["control_dt"])

    @property
    def max_linear(self) -> float:
        """The robot's speed limit (m/s) the env clips commands to."""
        return float(self.meta["action"]["robot_max_linear"])

    @property
    def max_angular(self) -> float:
        return float(self.meta["action"]["robot_max_angular"])

    @property
    def collision_distance(self) -> float:
        return float(self.meta["safety"]["collision_distance"])

    def describe(self) -> str:
        m = self.meta
        return (f"{m['algo']} policy for {m['env']} ({m['robot']}), {self.obs_size} observations, "
                f"{len(self.beam_angles)} beams, {'%d actions' % len(self.table) if self.discrete else 'continuous'}"
                f", {1 / self.control_dt:g} Hz")

    # ---------------------------------------------------------------- the network
    def _input(self, obs):
        x = obs
        if self._norm is not None:
            mean, std = self._norm
            x = np.clip((obs - mean) / std, -NORM_CLIP, NORM_CLIP)
        if not self._angles:
            return x
        angles = obs[..., self._angles]
        return np.concatenate([x[..., self._keep], np.cos(angles), np.sin(angles)], -1)

    def network(self, obs) -> np.ndarray:
        """The raw network output: the actor's action in [-1, 1] ([..., 2]) or Q ([..., n_actions];
        the mean over quantiles for QR-DQN)."""
        x = self._input(np.asarray(obs, np.float32))
        for layer in self.layers[:-1]:
            x = x @ layer["w"] + layer["b"]
            if "ln" in layer:
                mean = x.mean(-1, keepdims=True)
                var = np.square(x - mean).mean(-1, keepdims=True)
                x = (x - mean) / np.sqrt(var + LN_EPS) * layer["ln"][0] + layer["ln"][1]
            x = self._act(x)
        out = self._final(x @ self.layers[-1]["w"] + self.layers[-1]["b"])
        if self._heads > 1:
            out = out.reshape(out.shape[:-1] + (-1, self._heads)).mean(-1)
        return out.astype(np.float32)

    def action(self, obs):
        """The env's action: [..., 2] in [-1, 1] (continuous) or an action index (discrete)."""
        out = self.network(obs)
        return np.argmax(out, -1) if self.discrete else out

    def command(self, action):
        """Action -> (v, w), clipped to the robot's limits as the env does."""
        if self.discrete:
            row = self.table[np.asarray(action)]
            v, w = row[..., 0], row[..., 1]
        else:
            a = np.clip(np.asarray(action, np.float32), -1.0, 1.0)
            act = self.meta["action"]
            w = a[..., 0] * np.float32(act["max_angular_cmd"])
            v = np.float32(0.5) * (a[..., 1] + np.float32(1.0)) * np.float32(act["max_linear_cmd"])
        v = np.clip(v, -self.max_linear, self.max_linear)
        w = np.clip(w, -self.max_angular, self.max_angular)
        return v, w

    def __call__(self, obs):
        obs = np.asarray(obs, np.float32)
        if obs.shape[-1:] != (self.obs_size,):
            raise ValueError(f"observation must have {self.obs_size} entries (last axis), got shape {obs.shape}")
        v, w = self.command(self.action(obs))
        if obs.ndim == 1:
            return float(v), float(w)
        return v, w


def _resolve(path) -> Path:
    p = Path(os.fspath(path))
    if p.suffix != ".npz" and not p.exists() and os.sep not in str(path) and "/" not in str(path):
        shipped = POLICY_DIR / f"{path}.npz"
        if shipped.exists():
            return shipped
        raise PolicyFileError(f"{path}: no such policy file, and not a shipped policy (shipped: {names()})")
    if not p.exists():
        raise PolicyFileError(f"{p}: no such policy file")
    return p


def load(path) -> Policy:
    """A policy file (`jaxnav.export`'s .npz) or a shipped policy's name (`names()`)."""
    p = _resolve(path)
    try:
        with np.load(p, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as exc:
        raise PolicyFileError(f"{p}: not a policy file ({type(exc).__name__}: {exc})") from None
    if "meta" not in arrays:
        raise PolicyFileError(f"{p}: not a policy file (no header); a training checkpoint? export it with "
                              f"`python -m jaxnav.export RUN_DIR --out policy.npz`")
    try:
        meta = json.loads(arrays.pop("meta").tobytes().decode())
    except ValueError as exc:
        raise PolicyFileError(f"{p}: unreadable policy header ({exc})") from None
    version = meta.get("format_version")
    if version != FORMAT_VERSION:
        raise PolicyFileError(f"{p}: policy format version {version}, this jaxnav reads {FORMAT_VERSION}")
    try:
        return Policy(meta, arrays, str(p))
    except (KeyError, IndexError, ValueError) as exc:
        raise PolicyFileError(f"{p}: incomplete policy file ({type(exc).__name__}: {exc})") from None


def save(path, meta: dict, arrays: dict) -> None:
    """Write a policy file (used by `jaxnav.export`); atomically."""
    path = os.fspath(path)
    meta = {**meta, "format_version": FORMAT_VERSION}
    data = {k: np.asarray(v) for k, v in arrays.items()}
    data["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    parent = os.path.dirname(path)
    if parent:
        os.makedirs(parent, exist_ok=True)
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        np.savez(f, **data)
    os.replace(tmp, path)


# ------------------------------------------------------------------ observations (NumPy)
def wrap_angle(a):
    """[-pi, pi), as jaxnav.envs.nav.wrap_angle (float32 in, float32 out)."""
    a = np.asarray(a, np.float32)
    pi = np.float32(math.pi)
    return np.mod(a + pi, np.float32(2.0) * pi) - pi


def target_geometry(x, y, yaw, tx, ty):
    """(distance, angle to the target in the robot frame), float32, as the env computes them."""
    f = np.float32
    dx, dy = f(tx) - f(x), f(ty) - f(y)
    return np.hypot(dx, dy).astype(np.float32), wrap_angle(np.arctan2(dy, dx).astype(np.float32) - f(yaw))


def round2(x):
    return (np.round(np.asarray(x, np.float32) * np.float32(100.0)) / np.float32(100.0)).astype(np.float32)


def build_observation(layout: dict, ranges, pose, target, last_command=(0.0, 0.0)) -> np.ndarray:
    """The env's observation from ranges (m, one per policy beam, already cleaned), the base pose
    (x, y, yaw), the target (x, y) and the (v, w) command applied last (nav only)."""
    f = np.float32
    r = np.asarray(ranges, np.float32)
    x, y, yaw = (f(v) for v in pose)
    distance, angle = target_geometry(x, y, yaw, target[0], target[1])
    if layout["kind"] == "nav":
        extra = np.array([distance, angle, f(last_command[0]), f(last_command[1])], np.float32)
        return np.concatenate([r / f(layout["range_max"]), extra]).astype(np.float32)
    if layout["kind"] == "robotis":
        parts = [r, np.array([round2(angle), round2(distance)], np.float32)]
        if int(layout["size"]) == len(r) + 4:
            parts.append(np.array([round2(r.min()), f(np.argmin(r))], np.float32))
        return np.concatenate(parts).astype(np.float32)
    raise ValueError(f"unknown observation kind {layout['kind']!r}")


__all__ = ["FORMAT_VERSION", "Policy", "PolicyFileError", "load", "save", "names", "build_observation",
           "target_geometry", "wrap_angle"]
