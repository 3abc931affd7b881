"""The biped's balance metrics on a hand-made trajectory, the passive stand at the default push,
and the --baselines / --robustness commands at a tiny scale."""
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.envs import biped


def _fold(steps):
    """Run metrics_update over a list of per-step dicts of one-episode arrays."""
    m = biped.metrics_init(1)
    for t, s in enumerate(steps):
        m = biped.metrics_update(m, jnp.array([s.get("alive", 1.0)]), float(t), jnp.array([s["z"]]),
                                 jnp.array([s["dx"]]), jnp.array([s["vx"]]), jnp.array([s.get("wy", 0.0)]),
                                 jnp.array([s["push"]]))
    return biped.metrics_summary(m, dt=0.05)


def test_balance_metrics_on_a_hand_made_trajectory():
    # steps 0-1 at rest; a push on steps 2-5; the body moves until step 9 (speed 0.2 m/s), at step 10
    # its speed is 0.04 < 0.05 (but the pitch rate 0.3 > 0.25), at step 11 both are settled:
    # recovered at step 11, 11 - 2 + 1 = 10 steps = 0.5 s. A second push at steps 14-15 never settles.
    steps = [dict(z=0.915, dx=0.0, vx=0.0, push=0.0)] * 2
    steps += [dict(z=0.91 - 0.002 * i, dx=0.02 * i, vx=0.2, push=30.0) for i in range(4)]
    steps += [dict(z=0.90, dx=0.1, vx=0.2, push=0.0)] * 4
    steps += [dict(z=0.905, dx=0.1, vx=0.04, wy=0.3, push=0.0), dict(z=0.91, dx=0.1, vx=0.01, wy=0.1, push=0.0)]
    steps += [dict(z=0.91, dx=0.1, vx=0.0, push=0.0)] * 2
    steps += [dict(z=0.91, dx=-0.05, vx=-0.3, push=-30.0)] * 2 + [dict(z=0.88, dx=-0.3, vx=-0.5, push=0.0)]
    steps += [dict(z=0.5, dx=-0.6, vx=-1.0, push=0.0, alive=0.0)] * 3   # fallen: not counted
    b = _fold(steps)
    assert b["pushes"] == [2] and b["pushes_recovered"] == [1]
    assert b["recover_mean_s"] == [pytest.approx(0.5)] and b["recover_max_s"] == [pytest.approx(0.5)]
    assert b["z_min"] == [pytest.approx(0.88)]
    assert b["x_max"] == [pytest.approx(0.3)]
    z = [s["z"] for s in steps if s.get("alive", 1.0)]
    assert b["z_mean"] == [pytest.approx(np.mean(z), abs=1e-4)]


def test_balance_metrics_without_pushes_say_none():
    b = _fold([dict(z=0.915, dx=0.0, vx=0.0, push=0.0)] * 5)
    assert b["pushes"] == [0] and b["recover_mean_s"] == [None] and b["recover_max_s"] == [None]


def test_cpg_action_inverts_the_stand_mapping():
    from experiments import biped as exp
    from jaxnav.sim import cpg
    for f, a, o in [(3.0, 0.0, 0.0), (1.0, 0.15, -0.1), (5.0, 0.5, 0.3), (0.0, 0.0, 0.1)]:
        np.testing.assert_allclose(cpg.targets(cpg.CPGConfig(), jnp.array(exp.cpg_action(f, a, o))), [f, a, o],
                                   atol=1e-6)
    assert exp.cpg_action(3.0, 0.0, 0.0) == [0.0, 0.0, 0.0]


def test_baselines_and_robustness_commands_tiny(tmp_path):
    """--baselines and --robustness end to end at a tiny scale (a 200-step training run to test)."""
    from experiments import biped as exp
    run = tmp_path / "run"
    exp.main(["--model", "study", "--num-envs", "4", "--steps", "200", "--chunk-steps", "50", "--evals", "1",
              "--test-episodes", "2",
              "--test-steps", "30", "--out", str(run), "--no-progress", "--no-filmstrip", "--no-until-solved"])
    summary = json.loads((run / "summary.json").read_text())
    bal = summary["eval"]["balance"]
    assert len(bal["z_min"]) == 2 and all(0.0 < z < 1.0 for z in bal["z_min"] if z is not None)
    assert set(summary["eval"]["balance_summary"]) >= {"z_min", "z_mean", "x_max", "pushes_recovered",
                                                       "recover_mean_s"}
    tiny = ["--model", "study", "--magnitudes", "0", "40", "--test-episodes", "2", "--test-steps", "30", "--no-progress"]
    base = exp.main(["--baselines", "--out", str(tmp_path / "base"), *tiny])
    assert base["magnitudes"] == [0.0, 40.0] and len(base["zero"]) == 2 and len(base["best_constant"]) == 2
    assert len(base["all"][0]) == len(exp.CONSTANT_GRID)
    assert (tmp_path / "base" / "baselines.json").exists() and (tmp_path / "base" / "baselines.png").exists()
    rob = exp.main(["--robustness", str(run), *tiny])
    saved = json.loads((run / "robustness.json").read_text())
    assert (run / "robustness.png").exists()
    assert saved["magnitudes"] == [0.0, 40.0] and saved["seed"] == 0
    for k in ("learned", "zero", "best_constant"):
        assert len(saved[k]) == 2 and all(0 <= r["survived"] <= 2 for r in saved[k]), k
    # 30 steps end before the first push (3 s): nothing falls, every policy earns the same study
    # reward profile of its F: c + 1e-6 <= 1 + 1e-6 per step while T < 2 s, F rising to 3 Hz (c -> 1)
    assert saved["zero"][0]["survived"] == 2
    assert 20 < saved["zero"][0]["mean_reward"] <= 30 * (1 + 1e-6)
    assert rob["command"].startswith("python -m experiments.biped --robustness")


def test_passive_stand_survives_one_25_n_push_and_a_lean_survives_30_n_from_one_side_only():
    """The passive stand's limit (docs/biped.md): the zero action rides out a single 25 N push from
    either side and falls after one of 30 N; a hip lean of 0.1 rad towards a 30 N push survives it,
    and the same lean falls to the push from the other side."""
    import jaxnav
    from experiments import biped as exp
    zero, lean = [0.0, 0.0, 0.0], exp.cpg_action(3.0, 0.0, 0.1)
    one_push = dict(physics="native", push_randomization=0.0, push_period=60.0)  # at 3 s: +x in episode 0, -x in 1
    r = exp.test_constant(jaxnav.make("biped", push_magnitude=25.0, **one_push), [zero], jax.random.PRNGKey(0),
                          episodes=2, steps=140)[0]
    assert r["survived"] == 2 and r["balance"]["pushes"] == [1, 1]
    rz, rl = exp.test_constant(jaxnav.make("biped", push_magnitude=30.0, **one_push), [zero, lean],
                               jax.random.PRNGKey(0), episodes=2, steps=140)
    assert rz["survived"] == 0, rz["steps"]
    assert rl["steps"][0] == 140 and rl["steps"][1] < 140, rl["steps"]


def _headless(code, **env_vars):
    import os
    import subprocess
    import sys
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL")}
    env.update(env_vars)
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)


RENDER_TWICE = ("import mujoco; from jaxnav import render; from jaxnav.envs import biped; m = biped.load_model()\n"
                "for _ in range(2):\n"
                "    r = render.offscreen_renderer(m, 32, 32, what='frame.png')\n"
                "    print('renderer', r is not None)\n"
                "    r is not None and r.close()\n")


def test_headless_render_never_asks_glfw_for_a_display():
    """No display, MUJOCO_GL unset: EGL / OSMesa where installed, else one skip line; never GLFW's
    'DISPLAY environment variable is missing' warning."""
    out = _headless(RENDER_TWICE)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "GLFW" not in out.stderr and "DISPLAY" not in out.stderr, out.stderr[-2000:]
    lines = out.stdout.splitlines()
    assert lines.count("renderer True") == 2 or sum("skipped" in ln for ln in lines) == 1, lines


def test_render_switched_off_says_skipped_once():
    out = _headless(RENDER_TWICE, MUJOCO_GL="off")
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.splitlines() == ["frame.png skipped: MUJOCO_GL=off", "renderer False", "renderer False"], out.stdout
