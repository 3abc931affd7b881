"""The baselines (jaxnav.baselines, experiments.baselines) and the reproduce command on tiny settings."""
import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav
from jaxnav import agents, baselines, spaces
from experiments import baselines as score
from experiments import reproduce


def test_random_policy_draws_fresh_in_space_actions_every_step():
    box = baselines.random_policy(spaces.Box(-1.0, 1.0, (2,)), seed=3)
    disc = baselines.random_policy(spaces.Discrete(5), seed=3)

    @jax.jit
    def roll(obs):
        def step(c, _):
            return c, (box.policy(None, box.state, obs), disc.policy(None, disc.state, obs))
        return jax.lax.scan(step, 0, None, length=50)[1]
    a, d = jax.device_get(roll(jnp.zeros((4, 3))))   # the same observation every step
    assert a.shape == (50, 4, 2) and np.all(np.abs(a) <= 1) and len(np.unique(a)) > 300
    assert d.shape == (50, 4) and set(np.unique(d)) == set(range(5))
    again = baselines.random_policy(spaces.Box(-1.0, 1.0, (2,)), seed=3)
    np.testing.assert_array_equal(jax.device_get(again.policy(None, again.state, jnp.zeros((4, 3)))), a[0])


def test_constant_policy_is_its_state():
    c = baselines.constant_policy(np.zeros(3))
    out = c.policy(None, jnp.asarray([0.5, -1.0, 0.0]), jnp.ones((6, 16)))
    assert out.shape == (6, 3) and np.allclose(out, [0.5, -1.0, 0.0])
    assert baselines.constant_grid().shape == (27, 3)


def test_turn_then_drive_reaches_the_reward_shaping_target_and_random_does_not():
    res = score.reward_shaping([0], rewards=("positive",), scenarios=("no_obstacle",))
    scripted = res["scripted turn-then-drive"]["positive/no_obstacle"]["0"]
    rnd = res["random"]["positive/no_obstacle"]["0"]
    assert scripted["final_distance"] < 0.31 and scripted["accuracy"] > 0.95
    assert rnd["accuracy"] < 0.5
    with pytest.raises(ValueError, match="observe_heading"):
        baselines.turn_then_drive(jaxnav.make("reward-shaping"))


def test_greedy_episode_scores_like_the_study():
    """experiments.baselines.greedy_episode equals experiments.reward_shaping.greedy_episode on one agent."""
    from experiments import reward_shaping as study
    env = jaxnav.make("reward-shaping", reward="positive")
    acfg = agents.make_config("dqn", "reward-shaping-fast")
    st = agents.get("dqn").init(acfg, jax.random.PRNGKey(1), env.observation_space, env.action_space, 1)
    final, d0, _, _ = study.greedy_episode(env, "dqn", acfg, st)
    wrapped = baselines.Baseline("dqn", lambda s, obs: agents.get("dqn").policy(acfg, s, obs), st)
    assert score.greedy_episode(env, wrapped) == pytest.approx((final, d0), abs=1e-6)


def test_heading_controller_turns_toward_the_goal():
    env = jaxnav.make("robotis-stage1")
    b = baselines.heading_controller(env)
    obs = jnp.zeros((3, 26)).at[:, 24].set(jnp.asarray([1.0, 0.0, -1.0]))
    # actions 0..4 turn at +1.5 .. -1.5 rad/s: goal to the left -> 0, ahead -> 2, right -> 4
    assert list(np.asarray(b.policy(None, b.state, obs))) == [0, 2, 4]


def test_med_range_and_render():
    assert reproduce.med_range([3, 1, 2]) == "2 (1-3)" and reproduce.med_range([None]) == "-"
    text = "a\n<!-- table: t -->\nold\n<!-- /table -->\n<!-- table: other -->\nkept\n<!-- /table -->\nz"
    new = reproduce.render(text, {}, {"t": lambda r: "| x |"})
    assert new == "a\n<!-- table: t -->\n| x |\n<!-- /table -->\n<!-- table: other -->\nkept\n<!-- /table -->\nz"
    assert reproduce.render(new, {}, {"t": lambda r: "| x |"}) == new
    with pytest.raises(ValueError, match="closing"):
        reproduce.render("<!-- table: t -->\nno end", {}, {"t": lambda r: ""})


def test_headline_words_for_one_seed_and_many():
    assert reproduce.seeds_label([0]) == "seed 0" and reproduce.seeds_label([0, 1, 2]) == "seeds 0-2"
    assert reproduce.seeds_label([0, 2]) == "seeds 0, 2"
    assert reproduce._of(1, 1, "reach") == "reaches" and reproduce._of(0, 1, "pass") == "does not pass"
    assert reproduce._of(2, 5, "reach") == "2/5 seeds reach"


def test_reproduce_smoke(tmp_path, capsys):
    """One study on tiny settings: results.json, report.md, baselines; a second call keeps the run.
    (The other studies' summaries are read by the same code; their baselines have tests above.)"""
    out = str(tmp_path / "rep")
    argv = ["--only", "corridor", "--seeds", "0", "--out", out,
            "--args", "corridor=--num-envs 16 --steps 1024 --chunk-steps 32 --eval-missions 2 --eval-steps 40"]
    res = reproduce.main(argv)
    for key in ("corridor",):
        entry = res["studies"][key]
        assert entry["failed"] == [] and list(entry["runs"]) == ["0"], entry
        assert entry["baselines"], entry
    corridor = res["studies"]["corridor"]
    assert corridor["runs"]["0"]["eval_missions"] == 2
    assert corridor["baselines"]["random"]["0"]["missions"] == 2     # the learner's own test
    with open(os.path.join(out, "results.json")) as f:
        saved = json.load(f)
    assert saved["environment"]["cores"] == os.cpu_count() and saved["environment"]["jax"] == jax.__version__
    report = open(os.path.join(out, "report.md")).read()
    assert "## hrse corridor" in report and "Baseline, random" in report and "python -m experiments.corridor" in report
    capsys.readouterr()
    reproduce.main(argv)                                            # resumed: nothing runs again
    assert "1 of 1 run(s) kept" in capsys.readouterr().out
    with pytest.raises(ValueError, match="another --out"):
        reproduce.main(argv[:-2])                                   # other settings, same --out: refused

    # a solved seed's policy is exported for the robot (the tiny run stands in for a solved one)
    study, run_dir = reproduce.BY_KEY["corridor"], os.path.join(out, "corridor", "s0")
    solved = {"0": {"solved": True, "eval_success": 2, "eval_missions": 2}}
    exported = reproduce.export_policies(study, [(0, run_dir, [])], {"runs": solved}, out)
    assert exported == {"0": os.path.join("policies", "corridor-s0.npz")}
    from jaxnav import policy
    robot = policy.load(os.path.join(out, exported["0"]))
    v, w = robot(np.zeros(robot.obs_size, np.float32))
    assert abs(v) <= robot.max_linear + 1e-6 and abs(w) <= robot.max_angular + 1e-6
    unsolved = {"0": {"solved": True, "eval_success": 1, "eval_missions": 2}}
    assert reproduce.export_policies(study, [(0, run_dir, [])], {"runs": unsolved}, out) == {}
    assert not reproduce.solved(reproduce.BY_KEY["robotis-stage3"], {"success_rate": 0.89})
    assert reproduce.solved(reproduce.BY_KEY["robotis-stage3"], {"success_rate": 0.9})


def test_seed_metrics_read_each_study_summary():
    """The summary.json fields each study command writes -> per-seed headline metrics and one line."""
    robotis = {"env_steps_per_seed": 60000, "wall_s": 30.0, "per_seed": [
        {"seed": s, "success_rate": r, "missions": 50, "goals_per_episode": 6.5, "collision_free": 1.0}
        for s, r in ((0, 1.0), (1, 0.9), (2, 0.8))]}
    m = reproduce.seed_metrics(reproduce.BY_KEY["robotis-stage1"], robotis)
    assert list(m) == ["0", "1", "2"] and m["1"]["success_rate"] == 0.9 and m["0"]["wall_s"] == 10.0
    assert reproduce.headline("robotis-stage1", {"runs": m}) == "missions reached 90% (80%-100%) over seeds"
    shaping = {"seeds": [0, 1], "wall_s": 20.0, "results": {"dqn": {"positive": {"no_obstacle": {
        "accuracy_per_seed": [0.9, 0.7], "final_distance": [0.7, 2.1]}}}}}
    m = reproduce.seed_metrics(reproduce.BY_KEY["reward-shaping"], shaping)
    assert m["1"]["dqn/positive/no_obstacle"] == {"accuracy": 0.7, "final_distance": 2.1}
    assert "80.0% (70.0%-90.0%)" in reproduce.headline("reward-shaping", {"runs": m})
    biped = {"seed": 2, "env_steps": 40000, "push": 20.0, "time_to_solve": 50.0, "wall_s": {"total": 70.0},
             "eval": {"survived": 10, "episodes": 10, "mean_reward": 78.5, "solved": True}}
    m = reproduce.seed_metrics(reproduce.BY_KEY["biped"], biped)
    assert m["2"]["survived"] == 10 and m["2"]["solved"] is True
    corridor = {"seed": 0, "env_steps": 200000, "eval_steps": 1000, "wall_s": {"train_and_compile": 20.0, "eval": 2.0},
                "time_to_solve": {"env_steps": 150000, "wall_s": 18.0},
                "eval": {"success": 20, "collision": 0, "missions": 20}}
    plain = {"runs": reproduce.seed_metrics(reproduce.BY_KEY["corridor"], corridor)}
    human = {"runs": reproduce.seed_metrics(reproduce.BY_KEY["corridor-human"],
                                            dict(corridor, time_to_solve={"env_steps": 75000, "wall_s": 9.0}))}
    assert plain["runs"]["0"]["wall_s"] == 22.0
    assert reproduce.ratio_line(human, plain).startswith("env steps to solve with / without human data: 0.50x")


def test_imported_summaries_are_kept_as_finished_runs(tmp_path):
    """--import: earlier summary.json files sit where run_study keeps finished runs, by the seeds they hold."""
    one = tmp_path / "a.json"
    one.write_text(json.dumps({"seed": 4, "env_steps": 1, "eval": {"survived": 1, "episodes": 1, "mean_reward": 1.0,
                                                                  "solved": True}}))
    assert reproduce.place_imports(reproduce.BY_KEY["biped"], [str(one)], str(tmp_path / "out")) == (4,)
    assert (tmp_path / "out" / "biped" / "s4" / "summary.json").exists()
    many = tmp_path / "b.json"
    many.write_text(json.dumps({"env_steps_per_seed": 1, "wall_s": 1.0, "per_seed": [
        {"seed": s, "success_rate": 1.0, "missions": 5, "goals_per_episode": 1.0, "collision_free": 1.0} for s in (0, 2)]}))
    assert reproduce.place_imports(reproduce.BY_KEY["robotis-stage2"], [str(many)], str(tmp_path / "out")) == (0, 2)
    assert (tmp_path / "out" / "robotis-stage2" / "summary.json").exists()
