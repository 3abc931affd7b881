"""What the collision-avoidance study's own comparison costs on this machine.

    python -m benchmarks.study_scale                 # the study's DDPG: 500-wide nets, batch 512
    python -m benchmarks.study_scale --quick         # tiny nets, a few updates (smoke test)

The study (shared/spec/hrse_corridor.md) trains DDPG with a 500-500-500 actor and a split
500-wide critic, batch 512, one gradient update every 5 env steps once 512 transitions are
stored, for 80k env steps on one robot: (80,000 - 512) / 5 = 15,898 updates per run. With one
robot the env costs next to nothing (jaxnav steps thousands of robots in the time of one
update), so the updates set the time. This times `jaxnav.agents.ddpg.update` on the study's
config (preset `hrse`) in one jitted `lax.scan`, for one run and for R runs vmapped side by side
(the way `experiments.compare` runs its seeds), and projects the time of the whole comparison:
2 methods x seeds x updates per run / (run-updates per second). It also states the arithmetic:
multiply-adds per sample of one update (target actor and critic forward, critic forward and
backward, actor forward and backward, critic forward and its input gradient) and the sustained
GFLOP/s that implies, against the 30-minute budget of goal 4.

Writes benchmarks/results/<name>.json and .md (--quick: benchmarks/results/quick/).
"""
from __future__ import annotations

import argparse
import json
import math
import time

from benchmarks import common

STUDY = dict(width=500, batch=512, steps=80_000, learning_starts=512, update_every=5)


def parse_args(argv=None):
    p = common.ArgumentParser(prog="python -m benchmarks.study_scale", description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", default="1,10", help="comma-separated numbers of vmapped runs to time (default 1,10: "
                                                  "one run, and 5 seeds x 2 methods)")
    p.add_argument("--seeds", type=int, default=5, help="seeds per method in the projected comparison")
    p.add_argument("--updates", type=int, default=10, help="updates per timed call (one lax.scan)")
    p.add_argument("--repeats", type=int, default=3, help="timed calls per row (the fastest counts)")
    p.add_argument("--budget-min", type=float, default=30.0, help="goal 4's budget for the whole comparison")
    p.add_argument("--quick", action="store_true", help="16-wide nets, batch 32, 2 updates (smoke test)")
    p.add_argument("--out", default=None, help="results folder (default benchmarks/results)")
    p.add_argument("--name", default="study-scale-cpu-2core")
    args = p.parse_args(argv)
    common.check_positive(args, "seeds", "updates", "repeats", "budget_min")
    args.run_counts = common.int_list("--runs", args.runs)
    common.check_name(args.name)
    return args


def macs_per_sample(width: int, obs: int = 28, act: int = 2) -> int:
    """Multiply-adds of one DDPG update per batch sample, for the study's nets at `width`."""
    actor = obs * width + 2 * width * width + width * act            # 3 hidden layers, 2 heads
    critic = obs * width + act * width + 2 * width * width + width   # split first layer, 2 more, 1 out
    # target actor + target critic (y), critic forward + backward (x3), actor forward + backward (x3),
    # critic forward at pi(s) and its input gradient (x2)
    return actor + critic + 3 * critic + 3 * actor + 2 * critic


def time_updates(width: int, batch: int, runs: int, updates: int, repeats: int) -> float:
    """Fastest seconds per vmapped update (all `runs` at once) of the study's DDPG at `width`."""
    import jax
    import jax.numpy as jnp

    from jaxnav import agents, spaces
    from jaxnav.agents import ddpg

    cfg = agents.make_config("ddpg", "hrse", actor_hidden=(width,) * 3, critic_hidden=(width,) * 2,
                             critic_branch=width, batch_size=batch)
    obs_space, act_space = spaces.Box(-10.0, 10.0, (28,)), spaces.Box(-1.0, 1.0, (2,))
    state = jax.vmap(lambda k: ddpg.init(cfg, k, obs_space, act_space, 1))(
        jax.random.split(jax.random.PRNGKey(0), runs))
    batch_data = common.random_transitions(jax.random.PRNGKey(1), (runs, batch), 28, 2)

    @jax.jit
    def many(state, key):
        def body(st, k):
            st, info = jax.vmap(lambda s, b, kk: ddpg.update(cfg, s, b, kk))(
                st, batch_data, jax.random.split(k, runs))
            return st, info["q_mean"]
        return jax.lax.scan(body, state, jax.random.split(key, updates))

    state, _ = jax.block_until_ready(many(state, jax.random.PRNGKey(1)))  # compile + warm
    best = math.inf
    for r in range(repeats):
        t = time.perf_counter()
        state, q = jax.block_until_ready(many(state, jax.random.PRNGKey(2 + r)))
        best = min(best, time.perf_counter() - t)
        if not bool(jnp.all(jnp.isfinite(q))):
            raise FloatingPointError("non-finite Q in the timed updates")
    return best / updates


def markdown(res: dict) -> str:
    m = res["machine"]
    lines = [f"# The study's DDPG at its own scale ({m['cpu_model']}, {m['usable_cores']} cores)", "",
             f"{res['when']}, load {res['load_average']}. Nets {res['width']} wide, batch {res['batch']}; "
             f"{res['updates_per_run']:,d} updates per run ({res['steps']:,d} env steps, one update per "
             f"{res['update_every']} after {res['learning_starts']}); {res['macs_per_sample'] / 1e6:.2f} M multiply-adds "
             f"per sample, {res['gflop_per_update']:.2f} GFLOP per update.", "",
             "| vmapped runs | ms per update (all runs) | run-updates/s | GFLOP/s | those runs, 80k env steps each | "
             f"the comparison ({res['seeds']} seeds x 2 methods) |", "|---:|---:|---:|---:|---:|---:|"]
    for row in res["rows"]:
        lines.append(f"| {row['runs']} | {1e3 * row['s_per_update']:.1f} | {row['run_updates_per_s']:.1f} | "
                     f"{row['gflop_per_s']:.0f} | {row['runs_min']:.1f} min | {row['comparison_min']:.0f} min |")
    lines += ["", f"Goal 4's budget: {res['budget_min']:.0f} min for the whole comparison, i.e. "
              f"{res['needed_run_updates_per_s']:.0f} run-updates/s or {res['needed_gflop_per_s']:.0f} GFLOP/s "
              "sustained.", ""]
    return "\n".join(lines)


def main(argv=None):
    args = parse_args(argv)
    out = common.out_dir(args.out, args.quick)
    width, batch = (16, 32) if args.quick else (STUDY["width"], STUDY["batch"])
    updates = 2 if args.quick else args.updates
    repeats = 1 if args.quick else args.repeats
    per_run = math.ceil((STUDY["steps"] - STUDY["learning_starts"]) / STUDY["update_every"])
    gflop = 2 * batch * macs_per_sample(width) / 1e9
    total_run_updates = 2 * args.seeds * per_run
    rows = []
    for runs in args.run_counts:
        s = time_updates(width, batch, runs, updates, repeats)
        rate = runs / s
        rows.append({"runs": runs, "s_per_update": s, "run_updates_per_s": rate,
                     "gflop_per_s": gflop * rate, "runs_min": per_run * s / 60,
                     "comparison_min": total_run_updates / rate / 60})
        print(f"{runs:>3d} vmapped runs: {1e3 * s:8.1f} ms per update, {rate:7.1f} run-updates/s, "
              f"{gflop * rate:6.0f} GFLOP/s -> the {args.seeds}-seed comparison in "
              f"{rows[-1]['comparison_min']:.0f} min", flush=True)
    needed = total_run_updates / (60 * args.budget_min)
    res = {"when": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "machine": common.machine(),
           "load_average": common.load_average(), "versions": common.versions(), "quick": args.quick,
           "width": width, "batch": batch, **{k: STUDY[k] for k in ("steps", "learning_starts", "update_every")},
           "updates_per_run": per_run, "seeds": args.seeds, "macs_per_sample": macs_per_sample(width),
           "gflop_per_update": gflop, "rows": rows, "budget_min": args.budget_min,
           "needed_run_updates_per_s": needed, "needed_gflop_per_s": needed * gflop}
    (out / f"{args.name}.json").write_text(json.dumps(res, indent=1) + "\n")
    (out / f"{args.name}.md").write_text(markdown(res))
    print(f"goal 4's {args.budget_min:.0f} min need {needed:.0f} run-updates/s ({needed * gflop:.0f} GFLOP/s); "
          f"wrote {out / args.name}.json and .md")
    return res


if __name__ == "__main__":
    common.run(main)
