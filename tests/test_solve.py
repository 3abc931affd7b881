"""In-training evaluation, --until-solved and n-step returns (issue 9)."""
import csv
import dataclasses

import jax
import numpy as np
import pytest

from jaxnav import agents, trainer as train
from helpers import PointEnv, wrap  # the stand-in env and contract wrapper

NET = dict(actor_hidden=(64, 64), critic_hidden=(64, 64), batch_size=256, buffer_size=50_000,
           learning_starts=1000)


def _tcfg(**kw):
    base = dict(algo="td3", preset="parallel", num_envs=64, total_steps=64 * 1000, episode_length=50,
                chunk_steps=50, seed=0, eval_every=1, eval_missions=20, eval_steps=50)
    return train.TrainConfig(**{**base, **kw})


@pytest.fixture(scope="module")
def solved_run(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("solve"))
    acfg = agents.make_config("td3", "parallel", **NET)
    res = train.train(PointEnv(), _tcfg(until_solved=True), acfg, out_dir=out, wrap_fn=wrap, progress=False)
    return res, out


def test_until_solved_stops_at_the_first_perfect_evaluation(solved_run):
    res, out = solved_run
    tts = res.time_to_solve
    assert tts is not None, [r.get("eval_success") for r in res.history]
    last = res.history[-1]
    num_chunks = train.schedule(res.tcfg, res.acfg).num_chunks
    assert len(res.history) < num_chunks                  # stopped early
    assert last["eval_success"] == last["eval_missions"] == 20 and last["eval_collision"] == 0
    assert tts["env_steps"] == last["env_steps"] == res.env_steps
    assert all(r["eval_success"] < 20 for r in res.history[:-1])  # the first perfect one
    assert 0 < tts["wall_s"] <= res.wall_s + 5e-4         # rounded to ms; the run ends after the solve
    with open(f"{out}/metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert {"eval_success", "eval_collision", "eval_timeout", "eval_missions"} <= set(rows[0])
    assert int(rows[-1]["eval_success"]) == 20


def test_in_training_evaluation_equals_the_final_evaluation(solved_run):
    """Same missions (key 10_000 + seed), same length: the in-training counts are evaluate()'s."""
    res, _ = solved_run
    ev = train.evaluate(PointEnv(), "td3", res.acfg, res.carry.agent, jax.random.PRNGKey(10_000),
                        missions=20, episode_length=50)
    last = res.history[-1]
    assert (ev["success"], ev["collision"], ev["timeout"]) == \
        (last["eval_success"], last["eval_collision"], last["eval_timeout"])
    # an untrained policy is evaluated as not solved by the same compiled evaluator
    from jaxnav.trainer.evaluate import make_evaluator
    env = PointEnv()
    untrained = agents.get("td3").init(res.acfg, jax.random.PRNGKey(1), env.observation_space,
                                       env.action_space, 64)
    fn = make_evaluator(env, "td3", res.acfg, 20, 50, jax.random.PRNGKey(10_000), untrained)
    counts, _ = jax.device_get(fn(untrained, jax.random.PRNGKey(10_000)))
    assert int(np.sum(counts)) == 20 and int(counts[0]) <= 5


def test_each_evaluation_records_every_missions_outcome(solved_run):
    """`mission_outcomes`: one letter per mission (S success, C collision, T timeout) that agrees with the
    counts, and at the last evaluation with evaluate()'s outcome of each of the same missions."""
    res, out = solved_run
    evals = [r for r in res.history if "eval_missions" in r]
    for r in evals:
        codes = r["mission_outcomes"]
        assert len(codes) == 20 and set(codes) <= set("SCT")
        assert (codes.count("S"), codes.count("C"), codes.count("T")) == \
            (r["eval_success"], r["eval_collision"], r["eval_timeout"])
    ev = train.evaluate(PointEnv(), "td3", res.acfg, res.carry.agent, jax.random.PRNGKey(10_000),
                        missions=20, episode_length=50)
    assert evals[-1]["mission_outcomes"] == "".join(o[0].upper() for o in ev["outcomes"])
    with open(f"{out}/metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert rows[-1]["mission_outcomes"] == evals[-1]["mission_outcomes"]


def test_mission_codes_fall_back_to_letters_where_initials_clash():
    from jaxnav.trainer.evaluate import mission_codes, mission_outcomes
    assert mission_codes(("success", "collision", "timeout")) == "SCT"
    assert mission_codes(("reached", "rolled", "timeout")) == "abc"
    assert mission_outcomes(np.array([2, 0, 1, 0]), ("success", "collision", "timeout")) == "TSCS"


def test_unsolvable_evaluation_runs_to_the_end_without_time_to_solve():
    """Missions of one step cannot be reached: no time_to_solve, the whole budget runs."""
    acfg = agents.make_config("td3", "parallel", **NET)
    tcfg = _tcfg(total_steps=64 * 50 * 3, eval_steps=1, eval_every=2, until_solved=True)
    res = train.train(PointEnv(), tcfg, acfg, wrap_fn=wrap, progress=False)
    assert res.time_to_solve is None and len(res.history) == 3
    evals = [r for r in res.history if "eval_missions" in r]
    assert [r["chunk"] for r in evals] == [1, 2]  # every 2 chunks and after the last
    assert all(r["eval_timeout"] == 20 for r in evals)


def test_eval_settings_are_checked():
    with pytest.raises(ValueError, match="eval_every"):
        train.TrainConfig(eval_every=-1).validate()
    with pytest.raises(ValueError, match="until_solved"):
        train.TrainConfig(until_solved=True).validate()
    with pytest.raises(ValueError, match="eval_missions"):
        train.TrainConfig(eval_every=1, eval_missions=0).validate()


def _ring(vector_steps):
    """A uniform ring of capacity 8 holding 2 envs per vector step: (reward, terminated, truncated) per env."""
    from jaxnav.replay import Transition, uniform
    import jax.numpy as jnp
    ex = Transition(obs=jnp.zeros(1), action=jnp.zeros(1), reward=jnp.zeros(()), next_obs=jnp.zeros(1),
                    terminated=jnp.zeros(()), truncated=jnp.zeros(()))
    st = uniform.init(ex, 8)
    for t, envs in enumerate(vector_steps):
        r, te, tr = (jnp.array(v, jnp.float32) for v in zip(*envs))
        nxt = jnp.array([[100.0 * t + e] for e in range(2)])
        st = uniform.add_batch(st, Transition(obs=nxt - 1, action=jnp.zeros((2, 1)), reward=r, next_obs=nxt,
                                              terminated=te, truncated=tr))
    return st


def test_nstep_returns_by_hand():
    """gamma 0.5, n 3: stop after a truncation (bootstrap from its s') or a termination, and at the newest
    transition; the same env's next transition is one vector step (2 slots) on, across the ring's wrap."""
    import jax.numpy as jnp
    from jaxnav.replay import uniform
    steps = [[(1, 0, 0), (10, 0, 0)], [(2, 0, 1), (20, 1, 0)], [(4, 0, 0), (40, 0, 0)], [(8, 0, 0), (80, 0, 0)]]
    st = _ring(steps)
    b, disc = uniform.nstep_gather(st, jnp.array([0, 1, 2, 4, 6, 5]), 3, 2, 0.5)
    np.testing.assert_allclose(b.reward, [1 + 0.5 * 2, 10 + 0.5 * 20, 2, 4 + 0.5 * 8, 8, 40 + 0.5 * 80])
    np.testing.assert_allclose(disc, [0.25, 0.25, 0.5, 0.25, 0.5, 0.25])
    np.testing.assert_allclose(b.terminated, [0, 1, 0, 0, 0, 0])
    np.testing.assert_allclose(b.truncated, [1, 0, 1, 0, 0, 0])
    np.testing.assert_allclose(b.next_obs[:, 0], [100, 101, 100, 300, 300, 301])
    # one more vector step overwrites slots 0-1 (the ring wraps): env 0's t2 now sees t3 and t4
    st = _ring(steps + [[(16, 0, 0), (160, 0, 0)]])
    b, disc = uniform.nstep_gather(st, jnp.array([4, 6, 0]), 3, 2, 0.5)
    np.testing.assert_allclose(b.reward, [4 + 0.5 * 8 + 0.25 * 16, 8 + 0.5 * 16, 16])
    np.testing.assert_allclose(disc, [0.125, 0.25, 0.5])
    np.testing.assert_allclose(b.next_obs[:, 0], [400, 400, 400])
    # n = 1 is the plain transition
    b1, d1 = uniform.nstep_gather(st, jnp.array([4]), 1, 2, 0.5)
    assert float(b1.reward[0]) == 4 and float(d1[0]) == 0.5


def test_td3_mean_of_target_critics_and_per_sample_discount():
    import dataclasses
    import jax.numpy as jnp
    from jaxnav import spaces
    from jaxnav.agents import td3
    from jaxnav.replay import Transition
    cfg = td3.make_config("parallel", actor_hidden=(8,), critic_hidden=(8,), target_noise=0.0)
    obs_space, act_space = spaces.Box(-1, 1, (3,)), spaces.Box(-1, 1, (2,))
    st = td3.init(cfg, jax.random.PRNGKey(0), obs_space, act_space, 4)
    k = jax.random.PRNGKey(1)
    b = Transition(obs=jax.random.normal(k, (5, 3)), action=jnp.zeros((5, 2)), reward=jnp.arange(5.0),
                   next_obs=jax.random.normal(jax.random.PRNGKey(2), (5, 3)), terminated=jnp.zeros(5),
                   truncated=jnp.zeros(5))
    actor, critic = td3.ddpg.networks(cfg, 3, 2)
    nobs = td3.ddpg._obs(cfg, st, b.next_obs)
    q = td3._q_both(critic, st.target_critic, nobs, actor.apply(st.target_actor, nobs))
    r = b.reward * cfg.reward_scale
    y_min = td3.td_target(cfg, st, b, k)
    y_mean = td3.td_target(dataclasses.replace(cfg, clipped_double_q=False), st, b, k)
    np.testing.assert_allclose(y_min, r + cfg.gamma * q.min(0), rtol=1e-5)
    np.testing.assert_allclose(y_mean, r + cfg.gamma * q.mean(0), rtol=1e-5)
    assert float(jnp.max(jnp.abs(y_mean - y_min))) > 0
    disc = jnp.array([0.9, 0.81, 0.729, 1.0, 0.5])
    np.testing.assert_allclose(td3.td_target(cfg, st, b, k, disc), r + disc * q.min(0), rtol=1e-5)
    assert td3.make_config("parallel_nstep").clipped_double_q is False
    assert td3.make_config("parallel").clipped_double_q is True and td3.make_config("parallel").n_step == 1
    c51 = td3.make_config("parallel_c51")  # parallel_nstep + C51 critics
    assert (c51.num_atoms, c51.v_min, c51.v_max) == (101, -100.0, 100.0)
    assert dataclasses.replace(c51, num_atoms=0, v_min=-100.0, v_max=100.0) == td3.make_config("parallel_nstep")
    from experiments import corridor, recipes
    rc = recipes.recipe("corridor")
    assert (rc.eval_every, rc.algo, rc.preset, rc.angle_inputs, rc.restart_after) == \
        (1, "ddpg", "parallel_nstep", True, 8)
    assert rc.train_config(seed=3).chunk_steps == 50_000 // 512 and rc.train_config(seed=3).seed == 3
    assert recipes.recipe("corridor", full=True).train_config().num_envs == 1
    import jaxnav
    env = jaxnav.make("corridor")
    assert corridor.env_learner_overrides("corridor", env, {}) == {"angle_inputs": (25,)}
    assert env.observation_space.shape == (28,) and env.angle_observations == (25,)  # 24 beams, distance, angle
    assert corridor.env_learner_overrides("corridor", env, {"angle_inputs": ()}) == {}
    assert corridor.env_learner_overrides("maze", jaxnav.make("maze"), {}) == {}
    # the study's prioritized demo buffer samples 1-step transitions: n-step returns step down, unless set
    assert corridor.env_learner_overrides("corridor", env, {}, "prioritized", 3) == {"angle_inputs": (25,), "n_step": 1}
    assert corridor.env_learner_overrides("maze", env, {}, "mixed", 3) == {}
    assert corridor.env_learner_overrides("maze", env, {"n_step": 3}, "prioritized", 3) == {}
    from jaxnav.replay import demos as demo_replay  # the one rule behind this, solve's refusal and replay.make
    assert [demo_replay.samples_n_step(m) for m in demo_replay.MODES] == [m == "mixed" for m in demo_replay.MODES]
    # one recipe for experiments.corridor and experiments.solve
    rc, rm = corridor.default_learner("corridor"), corridor.default_learner("maze")
    assert (rc.algo, rc.preset, rc.steps, rc.restart_after, rc.train_env_overrides) == \
        ("ddpg", "parallel_nstep", 2_000_000, 8, {})
    assert (rm.algo, rm.preset, rm.steps, rm.restart_after, rm.train_env_overrides) == \
        ("td3", "parallel_nstep", 4_000_000, 0, {})
    # the recipe's agent config: the preset with the env's angle input
    assert rc.agent_config(env) == agents.make_config("ddpg", "parallel_nstep", angle_inputs=(25,))


def _fake_runs():
    """Two methods x 2 seeds of per-chunk rows with evaluations every chunk (no training)."""
    def rows(solve_at):
        out = []
        for c in range(4):
            steps = (c + 1) * 1000
            out.append({"env_steps": steps, "ep_return": -100.0 + 30 * c, "q_mean": -5.0 + c,
                        "eval_success": 20 if steps >= solve_at else 5 * c, "eval_collision": 0,
                        "eval_timeout": 0 if steps >= solve_at else 20 - 5 * c, "eval_missions": 20,
                        "eval_elapsed_s": 10.0 * (c + 1), "mission_outcomes": "S" * 20 if steps >= solve_at else "T" * 20})
        return out
    return {"TD3": {"rows": [rows(4000), rows(3000)]}, "TD3 + human data": {"rows": [rows(2000), rows(1000)]}}


def _merge_side_by_side(tmp_path, runs):
    """Each method written by experiments.solve into its own directory (plain/, human/), then --merge."""
    from experiments import solve
    for name, rec in runs.items():
        d = tmp_path / ("human" if name.endswith(solve.HUMAN) else "plain")
        d.mkdir()
        st = [next(r["env_steps"] for r in rs if r["eval_success"] == 20) for rs in rec["rows"]]
        summary = {"env": "corridor", "seeds": [0, 1], "num_envs": 4, "preset": "parallel_nstep",
                   "load_average": [1.0, 1.0, 1.0],
                   name: {"time_to_solve_env_steps": st, "solved": 2, "env_steps": solve._median_range(st)}}
        solve.write_outputs(str(d), summary, {name: rec}, 2, "test")
    return solve.main(["--merge", str(tmp_path / "plain"), str(tmp_path / "human"), "--out", str(tmp_path / "m")])


def test_solve_outputs_ratio_figures_and_merge(tmp_path):
    """experiments.solve: per-seed ratio of steps to solve, the figures, and --merge of side-by-side runs."""
    merged = _merge_side_by_side(tmp_path, _fake_runs())
    assert merged["TD3"]["time_to_solve_env_steps"] == [4000, 3000]
    assert merged["ratio_human_over_plain"]["per_seed"] == [0.5, 1000 / 3000]
    assert merged["ratio_of_medians"] == 1500 / 3500
    for f in ("solve.json", "solve_eval.png", "solve_curves.png", "solve_curves.csv"):
        assert (tmp_path / "m" / f).stat().st_size > 0, f


def test_solve_names_the_methods_after_the_learner(tmp_path):
    """--merge of DDPG runs: the methods are "DDPG" and "DDPG + human data", the ratio as for TD3."""
    from experiments import solve
    assert solve.method_names("ddpg") == ("DDPG", "DDPG + human data")
    assert solve._pair(["TD3 + human data", "TD3"]) == ("TD3", "TD3 + human data")
    fake = _fake_runs()
    merged = _merge_side_by_side(tmp_path, {"DDPG": fake["TD3"], "DDPG + human data": fake["TD3 + human data"]})
    assert merged["DDPG + human data"]["time_to_solve_env_steps"] == [2000, 1000]
    assert "TD3" not in merged and merged["ratio_of_medians"] == 1500 / 3500


def test_peer_table_names_both_rows():
    from benchmarks import solve as bsolve
    jrow = bsolve.jaxnav_row({"seed": 0, "eval": {"success": 20, "collision": 0, "timeout": 0, "missions": 20},
                              "env_steps": 700_000, "wall_s": {"train_and_compile": 150.0},
                              "time_to_solve": {"env_steps": 700_000, "wall_s": 140.0},
                              "algo": "td3", "preset": "parallel_c51", "num_envs": 512})
    assert jrow["who"] == "jaxnav TD3 (parallel_c51, 512 robots)"
    srow = {"who": "SB3 TD3 (256-256, 8 envs)", "seed": 0, "success": 3, "collision": 10, "timeout": 7,
            "missions": 20, "env_steps": 20_000, "wall_s": 150.0}
    md = bsolve.table({"budget_s": 150.0, "rows": [jrow, srow], "machine": {"cpu_model": "x"},
                       "load_average": [1, 1, 1]})
    assert "| 20/20 | 0 | 0 | 700,000 | 150 | 700,000 steps, 140 s |" in md
    assert "| 3/20 | 10 | 7 | 20,000 | 150 | not solved |" in md


def test_eval_env_is_what_the_in_training_evaluation_runs():
    """train(eval_env=...) evaluates on that task (here targets 5 m away, outside the square the
    robot may not leave: never reached), not on the training env; mismatched spaces are refused."""
    acfg = agents.make_config("td3", "parallel", **NET)
    tcfg = _tcfg(total_steps=64 * 50 * 2, eval_every=1, until_solved=False)
    far = PointEnv(goal_radius=5.0)
    res = train.train(PointEnv(), tcfg, acfg, wrap_fn=wrap, progress=False, eval_env=far)
    ev = train.evaluate(far, "td3", res.acfg, res.carry.agent, jax.random.PRNGKey(10_000), missions=20,
                        episode_length=50)
    last = res.history[-1]
    assert last["eval_success"] == ev["success"] == 0
    assert (last["eval_collision"], last["eval_timeout"]) == (ev["collision"], ev["timeout"])

    class Wider(PointEnv):
        @property
        def observation_space(self):
            from jaxnav import spaces
            return spaces.Box(-np.inf, np.inf, (5,))
    with pytest.raises(ValueError, match="eval_env's observation_space"):
        train.train(PointEnv(), tcfg, acfg, wrap_fn=wrap, progress=False, eval_env=Wider())


def test_restart_after_restarts_a_stalled_agent_keeps_replay_and_resumes_exactly(tmp_path):
    """restart_after=2 on a task whose evaluation never reaches a goal: the agent restarts after every
    second evaluation (fresh networks, replay and normaliser kept), and an interrupted run resumes
    into the same numbers."""
    acfg = agents.make_config("td3", "parallel", **dict(NET, learning_starts=500))
    tcfg = _tcfg(total_steps=64 * 50 * 5, eval_every=1, until_solved=False, restart_after=2)
    far = PointEnv(goal_radius=5.0)
    full = train.train(PointEnv(), tcfg, acfg, wrap_fn=wrap, progress=False, eval_env=far)
    assert [r["restarts"] for r in full.history] == [0, 1, 1, 2, 2]
    sizes = [r["buffer_size"] for r in full.history]
    assert sizes == sorted(sizes) and sizes[-1] == 64 * 50 * 5  # the replay is never emptied
    plain = train.train(PointEnv(), dataclasses.replace(tcfg, restart_after=0), acfg, wrap_fn=wrap,
                        progress=False, eval_env=far)
    assert "restarts" not in plain.history[-1]
    a, b = jax.tree.leaves(full.carry.agent.actor), jax.tree.leaves(plain.carry.agent.actor)
    assert any(not np.array_equal(x, y) for x, y in zip(a, b))
    from jaxnav.trainer.run import restarted_agent
    fresh = restarted_agent(full.loop, full.carry.agent, 0, 3)
    assert jax.tree.structure(fresh) == jax.tree.structure(full.carry.agent)
    np.testing.assert_array_equal(fresh.norm.mean, full.carry.agent.norm.mean)  # the normaliser is kept
    assert not np.array_equal(jax.tree.leaves(fresh.actor)[0], jax.tree.leaves(full.carry.agent.actor)[0])

    out = str(tmp_path / "run")
    train.train(PointEnv(), tcfg, acfg, out_dir=out, wrap_fn=wrap, progress=False, eval_env=far,
                stop_after_chunks=3, tensorboard=False)
    resumed = train.train(PointEnv(), None, out_dir=out, resume=out, wrap_fn=wrap, progress=False, eval_env=far,
                          tensorboard=False)
    assert [r["restarts"] for r in resumed.history] == [2, 2]
    for x, y in zip(jax.tree.leaves(resumed.carry.agent), jax.tree.leaves(full.carry.agent)):
        np.testing.assert_array_equal(x, y)
    # run_seeds restarts each seed on its own count, as train does
    many = train.run_seeds(PointEnv(), tcfg, acfg, [0, 1], wrap_fn=wrap, eval_env=far)
    assert [[r["restarts"] for r in rows] for rows in many.rows] == [[0, 1, 1, 2, 2]] * 2
    with pytest.raises(ValueError, match="restart_after needs in-training evaluation"):
        train.TrainConfig(restart_after=3).validate()


def test_run_seeds_keeps_each_seeds_agent_at_its_first_solve():
    """SeedsResult.solved_agents: a seed's agent as it was at its first all-goal evaluation (what
    experiments.reward_shaping --until-solved judges), None for a seed that never solves."""
    acfg = agents.make_config("td3", "parallel", **NET)
    tcfg = _tcfg(total_steps=64 * 50 * 12, until_solved=True)
    res = train.run_seeds(PointEnv(), tcfg, acfg, [0, 1], wrap_fn=wrap)
    assert res.time_to_solve is not None and len(res.solved_agents) == 2
    solved = [i for i, t in enumerate(res.time_to_solve) if t is not None]
    assert solved, [[r.get("eval_success") for r in rows] for rows in res.rows]
    last_chunk = len(res.rows[0]) - 1
    for i in solved:
        kept = res.solved_agents[i]
        ev = train.evaluate(PointEnv(), "td3", res.loop.acfg, kept, jax.random.PRNGKey(10_000 + i),
                            missions=20, episode_length=50)
        assert ev["success"] == 20, ev  # the kept agent is the one that solved
        final = jax.tree.map(lambda x: x[i], res.carry.agent)
        same = all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(kept), jax.tree.leaves(final)))
        # solved in the last chunk: the final agent; solved earlier: training went on after the snapshot
        assert same == (res.time_to_solve[i]["chunk"] == last_chunk)
    never = train.run_seeds(PointEnv(), _tcfg(total_steps=64 * 50 * 2, until_solved=False), acfg, [0, 1],
                            wrap_fn=wrap, eval_env=PointEnv(goal_radius=5.0))
    assert never.solved_agents == [None, None] and never.time_to_solve == [None, None]
    # each seed's rows carry its own missions' outcomes, one letter per mission, in step with its counts
    for rows in res.rows + never.rows:
        for r in (r for r in rows if "eval_missions" in r):
            assert len(r["mission_outcomes"]) == 20 and r["mission_outcomes"].count("S") == r["eval_success"]
    assert all("S" not in r["mission_outcomes"] for rows in never.rows for r in rows if "eval_missions" in r)
