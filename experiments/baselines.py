"""Score the trivial baselines of a study on the learner's own test, with its own evaluation code.

    python -m experiments.baselines --study corridor --seeds 0 1 2 --out runs/baselines-corridor.json
    python -m experiments.baselines --study biped --seeds 0
    python -m experiments.baselines --study robotis-stage1 --seeds 0 1 2
    python -m experiments.baselines --study reward-shaping

Studies and baselines (jaxnav.baselines):
  corridor, maze      random policy, scripted lidar controller; `jaxnav.trainer.evaluate` on the
                      final evaluation's missions (key 10000 + seed, --missions, --eval-steps)
  biped               the zero action, and the best constant action over the grid {-1, 0, 1}^3 of
                      (F, A, O) chosen on the in-training test's episodes (key 20000 + seed); both
                      scored by the study's final test (`experiments.biped.test_episodes`, key 10000 + seed);
                      --ankles: the ankle model, its grid {-1, 0, 1}^4, and the hand-tuned ankle feedback
  robotis-stage1..4   random policy, greedy heading controller; `jaxnav.trainer.evaluate` on the
                      study's missions (key 1000 + seed)
  reward-shaping      random policy, scripted turn-then-drive; one episode from the start, as the
                      study's greedy episode (the task is deterministic; the random policy's draws are
                      seeded), accuracy = 1 - final / initial distance

Writes --out (JSON): per baseline and seed the test's headline numbers.
"""
from __future__ import annotations

import argparse
import json
import os
import sys

STUDIES = ("corridor", "maze", "biped", "robotis-stage1", "robotis-stage2", "robotis-stage3", "robotis-stage4",
           "reward-shaping")


def _counts(ev: dict) -> dict:
    return {"missions": ev["missions"], **{n: int(ev[n]) for n in ev["outcome_names"]},
            "success_rate": ev[ev["goal"]] / ev["missions"]}


def navigation(env_name: str, seeds, missions: int = 20, eval_steps: int | None = None, key_base: int = 10_000) -> dict:
    """Random and scripted policies on the missions of `jaxnav.trainer.evaluate(key_base + seed)`."""
    import jax

    import jaxnav
    from jaxnav import baselines, trainer
    env = jaxnav.make(env_name)
    scripted = (baselines.lidar_controller(env) if env_name in ("corridor", "maze")
                else baselines.heading_controller(env))
    out = {}
    for seed in seeds:
        for b in (baselines.random_policy(env.action_space, seed), scripted):
            ev = trainer.evaluate(env, b, None, b.state, jax.random.PRNGKey(key_base + seed), missions=missions,
                                  episode_length=eval_steps)
            out.setdefault(b.name, {})[str(seed)] = _counts(ev)
    return out


def biped(seeds, episodes: int = 10, steps: int | None = None, push: float | None = None,
          grid_episodes: int = 2, ankles: bool = False) -> dict:
    """The zero action and the best constant action of a small (F, A, O) grid (with `ankles`, the
    ankle model: (F, A, O, ankle), and the hand-tuned ankle feedback) on the study's test.

    The constant is chosen by mean test reward (survivors first) on `grid_episodes` in-training test
    episodes of the first seed, then scored on every seed's final test like the learner."""
    import jax
    import numpy as np

    import jaxnav
    from experiments import biped as study
    from jaxnav import baselines
    steps = steps or study.TEST_STEPS
    env = jaxnav.make("biped", physics="native", ankles=ankles, **({} if push is None else {"push_magnitude": push}))
    dims = env.action_space.shape[0]
    const = baselines.constant_policy(np.zeros(dims, np.float32), "zero action")
    grid = baselines.constant_grid(dims=dims)
    scores = []
    for a in grid:
        ev, _ = study.test_episodes(env, const, None, jax.numpy.asarray(a), jax.random.PRNGKey(study.VAL_KEY + seeds[0]),
                                    episodes=grid_episodes, steps=steps)
        scores.append((ev["survived"], ev["mean_reward"]))
    best = grid[max(range(len(grid)), key=lambda i: scores[i])]
    out = {"grid": {"values": [-1.0, 0.0, 1.0], "chosen_on": f"{grid_episodes} in-training test episodes, seed {seeds[0]}",
                    "scores": [{"action": [float(v) for v in a], "survived": s, "mean_reward": round(r, 2)}
                               for a, (s, r) in zip(grid, scores)]}}
    for name, action in (("zero action", np.zeros(dims, np.float32)),
                         ("best constant action " + str([float(v) for v in best]), best)):
        for seed in seeds:
            ev, _ = study.test_episodes(env, const, None, jax.numpy.asarray(action),
                                        jax.random.PRNGKey(study.TEST_KEY + seed), episodes=episodes, steps=steps)
            out.setdefault(name, {})[str(seed)] = {k: ev[k] for k in ("episodes", "survived", "mean_reward",
                                                                      "solved_episodes", "solved")}
    if ankles:
        policy, theta = study.ankle_feedback(env)
        for seed in seeds:
            ev = study.test_policies(env, policy, theta, 1, jax.random.PRNGKey(study.TEST_KEY + seed),
                                     episodes=episodes, steps=steps)[0]
            out.setdefault("ankle feedback (hand-tuned)", {})[str(seed)] = {
                k: ev[k] for k in ("episodes", "survived", "mean_reward", "solved_episodes", "solved")}
    return out


def greedy_episode(env, baseline) -> tuple[float, float]:
    """One episode from `env.reset(PRNGKey(0))` as `experiments.reward_shaping.greedy_episode` runs
    it: (final distance, initial distance)."""
    import jax
    import jax.numpy as jnp

    @jax.jit
    def run(state):
        s0 = env.reset(jax.random.PRNGKey(0))

        def step(c, _):
            s, alive, final = c
            ns = env.step(s, baseline.policy(None, state, s.obs[None])[0])
            final = jnp.where(alive, ns.info["distance"], final)
            return (ns, alive & (ns.done == 0), final), None

        (_, _, final), _ = jax.lax.scan(step, (s0, jnp.asarray(True), s0.info["distance"]), None,
                                        length=env.episode_length)
        return final, s0.info["distance"]
    final, d0 = jax.device_get(run(baseline.state))
    return float(final), float(d0)


def reward_shaping(seeds, rewards=("negative", "positive"), scenarios=("no_obstacle", "obstacle")) -> dict:
    """Accuracy (1 - final / initial distance) of the random and turn-then-drive policies."""
    import jaxnav
    from jaxnav import baselines
    out = {}
    for reward in rewards:
        for scen in scenarios:
            env = jaxnav.make("reward-shaping", reward=reward, obstacle=scen == "obstacle")
            seen = jaxnav.make("reward-shaping", reward=reward, obstacle=scen == "obstacle", observe_heading=True)
            for seed in seeds:
                for b, e in ((baselines.random_policy(env.action_space, seed), env),
                             (baselines.turn_then_drive(seen), seen)):
                    final, d0 = greedy_episode(e, b)
                    out.setdefault(b.name, {}).setdefault(f"{reward}/{scen}", {})[str(seed)] = {
                        "final_distance": round(final, 3), "initial_distance": round(d0, 3),
                        "accuracy": 1.0 - final / d0}
    return out


def score(study: str, seeds, **kw) -> dict:
    if study in ("corridor", "maze"):
        return navigation(study, seeds, kw.get("missions") or 20, kw.get("eval_steps") or 1000)
    if study.startswith("robotis-stage"):
        return navigation(study, seeds, kw.get("missions") or 50, None, key_base=1000)
    if study == "biped":
        return biped(seeds, kw.get("episodes") or 10, kw.get("eval_steps"), kw.get("push"),
                     ankles=bool(kw.get("ankles")))
    if study == "reward-shaping":
        return reward_shaping(seeds)
    raise ValueError(f"unknown study {study!r}; known: {', '.join(STUDIES)}")


def main(argv=None):
    from jaxnav import cli
    p = cli.ArgumentParser(prog="python -m experiments.baselines", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--study", required=True, choices=STUDIES)
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--missions", type=int, default=None, help="navigation: missions per seed (default: the study's)")
    p.add_argument("--eval-steps", type=int, default=None, help="steps per mission / test episode (default: the study's)")
    p.add_argument("--episodes", type=int, default=None, help="biped: test episodes per seed (default 10)")
    p.add_argument("--push", type=float, default=None, help="biped: push magnitude, N (default: the task's)")
    p.add_argument("--ankles", action="store_true", help="biped: the ankle model (experiments.biped's default)")
    p.add_argument("--out", default=None, help="JSON file (default: print only)")
    a = p.parse_args(argv)
    if a.ankles and a.study != "biped":
        p.error("--ankles: only with --study biped")
    res = {"study": a.study, "seeds": a.seeds,
           "baselines": score(a.study, a.seeds, missions=a.missions, eval_steps=a.eval_steps, episodes=a.episodes,
                              push=a.push, ankles=a.ankles)}
    text = json.dumps(res, indent=1)
    if a.out:
        os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
        with open(a.out, "w") as f:
            f.write(text)
    print(text if not a.out else f"wrote {a.out}", file=sys.stdout)
    return res


if __name__ == "__main__":
    from jaxnav import cli
    cli.run(main)
