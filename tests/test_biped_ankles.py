"""The biped's ankle extension (BipedConfig(ankles=True), models/robots/sarah_ankles.xml): the model at
rest, the 4th action moving the ankles, the zero action standing, and control mattering: a feedback
on the ankle rides out pushes the passive stand falls to."""
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import jaxnav
from jaxnav.envs import biped


def test_ankle_model_has_two_actuated_ankles_and_stands_on_its_four_pads():
    m = biped.load_model("sarah_ankles")
    ref = biped.load_model("sarah")
    for side in ("left", "right"):
        j = m.joint(f"{side}_ankle")
        assert j.type[0] == mujoco.mjtJoint.mjJNT_HINGE and np.allclose(j.axis, [0, 1, 0])
        assert m.actuator(f"{side}_ankle").trntype[0] == mujoco.mjtTrn.mjTRN_JOINT
    assert m.nu == ref.nu + 2 and m.actuator("push_x").id == m.nu - 1
    assert np.sum(m.body_mass) == pytest.approx(np.sum(ref.body_mass))
    d = mujoco.MjData(m)
    for _ in range(600):
        mujoco.mj_step(m, d)
    forces = [d.sensordata[m.sensor_adr[m.sensor(n).id]] for n in biped.FORCE_SENSORS]
    weight = np.sum(m.body_mass) * 9.81
    assert sum(forces) == pytest.approx(weight, rel=0.02) and min(forces) > 0.15 * weight
    # the pads sit where sarah.xml's do: the standing height matches
    dr = mujoco.MjData(ref)
    for _ in range(600):
        mujoco.mj_step(ref, dr)
    assert d.qpos[2] == pytest.approx(dr.qpos[2], abs=0.01)


def test_the_study_model_is_unchanged_by_default():
    env = jaxnav.make("biped", physics="native")
    assert env.action_space.shape == (3,) and env.observation_space.shape == (16,)
    assert env.mj_model.nu == 7
    with pytest.raises(ValueError, match="action must have shape"):
        env.step(env.reset(jax.random.PRNGKey(0)), jnp.zeros(4))
    with pytest.raises(ValueError, match="ankle_max"):
        jaxnav.make("biped", ankles=True, ankle_max=0.8)


def test_zero_action_stands_and_the_4th_action_pitches_the_ankles():
    env = jaxnav.make("biped", physics="native", ankles=True, push_magnitude=0.0)
    assert env.action_space.shape == (4,) and env.observation_space.shape == (18,)
    s0 = env.reset(jax.random.PRNGKey(0))
    step = jax.jit(env.step)
    s = s0
    for _ in range(100):  # 5 s of the zero action: at rest, the ankles at 0
        s = step(s, jnp.zeros(4))
    assert float(s.done) == 0.0
    assert np.abs(np.asarray(s.obs[16:18])).max() < 0.01
    assert float(s.pipeline_state.qpos[2]) == pytest.approx(float(s0.pipeline_state.qpos[2]), abs=0.005)
    assert np.abs(np.asarray(s.pipeline_state.qvel)).max() < 0.01
    # a[3] = +-0.1 asks both ankles for +-0.03 rad: they turn that way (further, by the servo's
    # deflection under the weight shifted over the feet) and the robot stays up
    for sign in (1.0, -1.0):
        s = s0
        for _ in range(10):
            s = step(s, jnp.array([0.0, 0.0, 0.0, 0.1 * sign]))
        ankles = sign * np.asarray(s.obs[16:18])
        assert np.all(ankles > 0.02) and np.all(ankles < 0.1), ankles
        assert float(s.done) == 0.0


def test_ankle_feedback_rides_out_25_n_pushes_that_topple_the_passive_stand():
    """One push of 25 N from either side (episode 0 +x, episode 1 -x): the zero action falls, the
    hand-tuned ankle feedback (experiments.biped.ANKLE_FEEDBACK) stands."""
    from experiments import biped as exp
    env = jaxnav.make("biped", physics="native", ankles=True, push_magnitude=25.0, push_randomization=0.0,
                      push_period=60.0)
    rest = env.reset(jax.random.PRNGKey(0)).obs
    zero = np.zeros_like(exp.ankle_feedback_theta())
    zero[0, -1] = -1.0
    fb, passive = exp.test_policies(env, exp.feedback_policy(rest, ankles=True),
                                    jnp.asarray(np.stack([exp.ankle_feedback_theta(), zero]), jnp.float32), 2,
                                    jax.random.PRNGKey(0), episodes=2, steps=200)
    assert fb["survived"] == 2 and fb["balance"]["pushes_recovered"] == [1, 1], fb["steps"]
    assert passive["survived"] == 0, passive["steps"]


def test_shaped_reward_posture_term_grows_toward_a_fall_and_tests_keep_the_study_reward():
    """posture_weight: the shaped reward loses posture_weight x the distance to a fall, about 0 at rest
    and larger while a push moves the body; the study's reward (and so every test) has no such term."""
    kw = dict(physics="native", ankles=True, push_magnitude=20.0, push_randomization=0.0, push_start=0.5)
    shaped = jaxnav.make("biped", reward="shaped", alive_bonus=1.0, posture_weight=0.5, **kw)
    study = jaxnav.make("biped", **kw)
    a = jnp.zeros(4)
    ss, st = shaped.reset(jax.random.PRNGKey(0)), study.reset(jax.random.PRNGKey(0))
    step_shaped, step_study = jax.jit(shaped.step), jax.jit(study.step)
    dist = []
    for _ in range(20):  # 1 s: at rest, then the 0.2 s push from 0.5 s
        ss, st = step_shaped(ss, a), step_study(st, a)
        d = float(shaped.posture_distance(ss.pipeline_state))
        assert 0.0 <= d <= 1.0
        assert float(ss.reward) == pytest.approx(float(st.reward) + 1.0 - 0.5 * d, abs=1e-5)
        dist.append(d)
    assert max(dist[:9]) < 0.01 and max(dist[10:]) > 0.05, dist
    with pytest.raises(ValueError, match="posture_weight"):
        jaxnav.make("biped", posture_weight=-1.0)


def test_default_command_learns_on_the_ankle_model_from_the_feedback_demonstrations(tmp_path, monkeypatch):
    """python -m experiments.biped with no model flag: the ankle model, the ankle recipe and the hand-tuned
    feedback's demonstrations (tiny: 64 of them, 3 pretraining updates); the summary says so, and the
    demonstrations are the feedback's actions in the training env."""
    import json

    from experiments import biped as exp
    monkeypatch.setitem(exp.DEMO_RECIPE, "replay", dict(exp.DEMO_RECIPE["replay"], pretrain_updates=3))
    out = tmp_path / "run"
    exp.main(["--num-envs", "4", "--steps", "64", "--chunk-steps", "16", "--evals", "1", "--demo-steps", "64",
              "--test-episodes", "2", "--test-steps", "20", "--out", str(out), "--no-progress", "--no-filmstrip"])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["env_config"]["ankles"] is True and summary["num_envs"] == 4
    assert summary["demos"]["transitions"] == 64 and summary["demos"]["replay"]["pretrain_updates"] == 3
    assert summary["agent_config"]["bc_weight"] == exp.DEMO_RECIPE["agent"]["bc_weight"] > 0
    assert summary["agent_config"]["updates_per_step"] == exp.ANKLE_RECIPE["agent"]["updates_per_step"]
    # the recorded actions are the feedback's (plus the recipe's small noise): F at 3 Hz (a0 = 0 + noise),
    # A held at 0 (a1 = tanh(-1) + noise), and no ankle action outside [-1, 1]
    args = exp.parse_args(["--demo-steps", "64"])
    train_env = jaxnav.make("biped", **exp.env_overrides(args, training=True))
    demos = exp.feedback_demos(train_env, 64, seed=0)
    assert demos.count == 64 and demos.action.shape == (64, 4) and demos.obs.shape == (64, 18)
    assert abs(float(np.mean(demos.action[:, 0]))) < 0.05
    assert abs(float(np.mean(demos.action[:, 1])) - np.tanh(-1.0)) < 0.05
    assert np.all(np.abs(demos.action) <= 1.0) and float(np.sum(demos.terminated)) == 0.0


def test_study_model_needs_no_demonstrations_and_refuses_them():
    from experiments import biped as exp
    assert exp.parse_args(["--model", "study"]).demos is None
    assert exp.parse_args(["--full"]).ankles is False
    assert exp.parse_args(["--demos", "none"]).demos is None and exp.parse_args([]).demos == "feedback"
    with pytest.raises(SystemExit):
        exp.parse_args(["--model", "study", "--demos", "feedback"])
