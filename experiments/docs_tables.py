"""The study pages' tables, each generated from the JSON its page names (`python -m experiments.reproduce
--docs` rewrites them; tests/test_docs.py checks the committed pages equal what these give).

A generator takes the reproduce report's results (unused here: these tables read their own committed JSON)
and returns the table's markdown. PAGE_TABLES maps a page's `<!-- table: NAME -->` to its generator.
Facts a paper reports (not in any JSON) are named constants below, with where they come from.
"""
from __future__ import annotations

import glob
import json
import os
import statistics
from typing import Callable, Optional

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


# ----------------------------------------------------------------------------- helpers
def load(path: str) -> Optional[dict]:
    """A committed JSON file (path relative to the checkout), or None if it is missing."""
    full = os.path.join(ROOT, path)
    if not os.path.exists(full):
        return None
    with open(full) as f:
        return json.load(f)


def table(header: list[str], rows: list[list[str]], align: str = "") -> str:
    """A markdown table; `align` holds one letter per column, "r" right-aligns it (default left)."""
    rule = ["---:" if a == "r" else "---" for a in align.ljust(len(header), "l")]
    out = ["| " + " | ".join(header) + " |", "|" + "|".join(rule) + "|"]
    out += ["|" + "|".join(f" {c} " if c != "" else " " for c in (str(c).replace("|", "/") for c in row)) + "|"
            for row in rows]
    return "\n".join(out)


def _missing(*paths: str) -> Optional[str]:
    gone = [p for p in paths if not os.path.exists(os.path.join(ROOT, p))]
    return f"({', '.join(gone)} missing)" if gone else None


def _mr(values, fmt="{:.1f}", centre=None) -> str:
    """'median (min-max)' (or `centre`, e.g. the mean, in place of the median), the range shown even when
    it is one value."""
    centre = statistics.median(values) if centre is None else centre
    return f"{fmt.format(centre)} ({fmt.format(min(values))}-{fmt.format(max(values))})"


def _pct_span(median, lo, hi) -> str:
    """'median% [min%, max%]'."""
    return f"{median:.0%} [{lo:.0%}, {hi:.0%}]"


def _seeds(seeds) -> str:
    """0, 1, 2 -> '0-2'; others comma-separated."""
    seeds = sorted(seeds)
    if len(seeds) > 2 and seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}-{seeds[-1]}"
    return ", ".join(map(str, seeds))


def _of(counts: dict, key: str = "success") -> str:
    """{'success': 47, 'collision': 3, ...} -> '47/50 (3 collisions)'."""
    n = counts.get("missions") or sum(counts.get(k, 0) for k in ("success", "reached", "collision", "timeout"))
    text = f"{counts[key]}/{n}"
    extra = [f"{counts[k]} {k}{'s' if counts[k] > 1 else ''}" for k in ("collision", "timeout") if counts.get(k)]
    return text + (f" ({', '.join(extra)})" if extra else "")


def _arg(command: str, flag: str) -> Optional[str]:
    """The value after `flag` in a command line."""
    words = command.replace(";", " ").split()
    return words[words.index(flag) + 1] if flag in words else None


# ----------------------------------------------------------------------------- docs/biped.md
BIPED = "docs/biped"
BIPED_ANKLES = "docs/biped/ankles"   # the ankle extension's results (BipedConfig(ankles=True))
# shared/spec/sarah_biped.md, "Reported results": keras-rl DDPG trained 1,000,000 steps; the final test's
# rewards (table 4.2); about half of the test episodes fell
STUDY_BIPED = {"env_steps": 1_000_000, "survived": "about half", "rewards": (18.8, 25.4, 4.8, 25.4, 18.8)}


def _survived(r: dict, episodes: int) -> str:
    return f"{r['survived']}/{episodes}"


def _balance(b: dict) -> str:
    mean = "-" if b["recover_mean_s"] is None else f"{b['recover_mean_s']:.2f}"
    return f"{b['z_min']:.3f} / {b['x_max']:.3f} / {b['pushes_recovered']} of {b['pushes']} / {mean}"


def _action(r: dict) -> str:
    ankle = f", {r['ankle_rad']:g}" if "ankle_rad" in r else ""
    return f"({r['F_hz']:g}, {r['A']:g}, {r['O_rad']:g}{ankle})"


def biped_baselines(_results: dict, folder: str = BIPED) -> str:
    """The passive stand (zero action, best constant action of the grid) against push magnitude; with
    the ankle extension also the hand-tuned ankle feedback."""
    path = f"{folder}/baselines.json"
    d = load(path)
    if d is None:
        return _missing(path)
    n = d["test"]["episodes"]
    fb = d.get("ankle_feedback")
    rows = [[f"{m:g}", _survived(z, n), f"{z['mean_reward']:.1f}", _action(b), _survived(b, n),
             f"{b['mean_reward']:.1f}", *((_survived(fb[i], n), f"{fb[i]['mean_reward']:.1f}") if fb else ()),
             _balance(z["balance_summary"])]
            for i, (m, z, b) in enumerate(zip(d["magnitudes"], d["zero"], d["best_constant"]))]
    best = "best constant (F Hz, A, O rad, ankle rad)" if fb else "best constant (F Hz, A, O rad)"
    return table(["push (N)", "zero action: survived", "its study reward", best, "survived", "its study reward",
                  *(("ankle feedback: survived", "its study reward") if fb else ()),
                  "zero action: lowest height (m) / largest excursion (m) / pushes recovered / mean recovery (s)"], rows)


def biped_search(_results: dict, folder: str = BIPED) -> str:
    """CEM over constant and feedback policies at fixed pushes, then the study's test."""
    path = f"{folder}/search.json"
    d = load(path)
    if d is None:
        return _missing(path)
    rows = []
    for s in d["searches"]:
        t = s["test"]
        rows.append([f"{s['magnitude']:g} N", s["family"], ", ".join(str(h["best_survived"]) for h in s["history"]),
                     f"{t['survived']}/{d['test']['episodes']}", f"{min(t['steps'])}-{max(t['steps'])}",
                     f"{t['mean_reward']:.1f}"])
    return table(["push (exactly)", "family", f"search episodes survived (best policy per iteration, of "
                  f"{d['searches'][0]['episodes']})", "study's test: survived", "steps survived per episode",
                  "study reward"], rows)


def _test_row(label: str, env_steps: str, ev: dict, episodes: int) -> list[str]:
    b = ev["balance_summary"]
    return [label, env_steps, f"{ev['survived']}/{episodes}", _mr(ev["rewards"], centre=ev["mean_reward"]), f"{b['z_min']:.3f}",
            f"{b['x_max']:.3f}", f"{b['pushes_recovered']} of {b['pushes']}",
            "-" if b["recover_mean_s"] is None else f"{b['recover_mean_s']:.2f} / {b['recover_max_s']:.2f}"]


def biped_results(_results: dict, folder: str = BIPED, demonstrator: str | None = None) -> str:
    """Per seed the learned policy's final test; the median over seeds; the passive stand; the study.
    `demonstrator`: a baselines.json whose `ankle_feedback` rows (the hand-tuned ankle feedback) go beside."""
    paths = sorted(glob.glob(os.path.join(ROOT, folder, "summary-s*.json")))
    summaries = sorted((load(os.path.relpath(p, ROOT)) for p in paths), key=lambda s: s["seed"])
    robust = load(f"{folder}/robustness-s0.json")
    if robust is None and load(f"{folder}/baselines.json") is not None:
        # no robustness run: the passive stand from --baselines, whose test episodes (key 10000) are seed 0's
        robust = dict(load(f"{folder}/baselines.json"))
        robust["seed"] = robust["test"]["key"] - 10_000
    if not summaries or robust is None:
        return _missing(f"{folder}/summary-s0.json", f"{folder}/robustness-s0.json") or "(no summaries)"
    rows = [_test_row(str(s["seed"]), f"{s['env_steps']:,}", s["eval"], s["eval"]["episodes"]) for s in summaries]
    n = summaries[0]["eval"]["episodes"]
    survived = [s["eval"]["survived"] for s in summaries]
    rows.append([f"jaxnav, median (range) over seeds {_seeds(s['seed'] for s in summaries)}",
                 _mr([s["env_steps"] for s in summaries], "{:,}"),
                 f"{statistics.median(survived):g}/{n} ({min(survived)}-{max(survived)})",
                 _mr([s["eval"]["mean_reward"] for s in summaries]), "", "", "", ""])
    # the passive stand on the robustness run's test episodes, at the push the seeds were tested with
    k = robust["magnitudes"].index(summaries[0]["push"])
    zero, best = robust["zero"][k], robust["best_constant"][k]
    same = _action(zero) == _action(best)
    stands = [("zero action = best constant action", zero)] if same else [("zero action", zero),
                                                                           (f"best constant action {_action(best)}", best)]
    rows += [_test_row(f"{label} (seed {robust['seed']}'s test episodes)", "-", r, robust["test"]["episodes"])
             for label, r in stands]
    if demonstrator is not None:
        fb = load(demonstrator)
        if fb is None:
            return _missing(demonstrator)
        i = fb["magnitudes"].index(summaries[0]["push"])
        rows.append(_test_row(f"hand-tuned ankle feedback, the demonstrator (seed {fb['test']['key'] - 10_000}'s "
                              "test episodes)", "-", fb["ankle_feedback"][i], fb["test"]["episodes"]))
    paper = STUDY_BIPED["rewards"]
    rows.append(["the study (table 4.2)", f"{STUDY_BIPED['env_steps']:,}", STUDY_BIPED["survived"],
                 f"best {max(paper):.1f} ({min(paper):.1f}-{max(paper):.1f})", "-", "-", "-", "-"])
    return table(["seed", "env steps trained", "test survived", "study reward, mean (range)", "lowest height (m)",
                  "largest excursion (m)", "pushes recovered", "mean / longest recovery (s)"], rows)


# the ankle recipe's variants (docs/biped.md): the JSON files (summary.json of `--ankles` runs) and what
# each changes from `python -m experiments.biped --demos none --seeds S` (the ankle recipe, pure RL)
BIPED_ANKLE_VARIANTS = (
    (("evals-5-s0",), "`--evals 5` (a test every 30k steps)"),
    (("no-until-solved-s0",), "`--no-until-solved` (all 150k steps)"),
    (("updates-8-evals-5-s0",), "`--set updates_per_step=8 --evals 5`"),
    (("slow-actor-no-until-solved-s0",), "`--set tau=0.01 actor_lr=1e-4 --no-until-solved`"),
    (("ankle-noise-0.5-s1", "ankle-noise-0.5-s2"), "`--set noise_scale=1,1,0.25,0.5` (twice the ankle's noise)"),
    (("steps-300k-s2",), "`--steps 300000 --evals 15` (twice the steps, a test every 20k)"),
    (("evals-15-s1", "evals-15-s2"), "`--evals 15` (a test every 10k steps)"),
    (("posture-1-s1",), "`--posture-weight 1` (twice the posture term)"),
    (("ddpg-s1",), "`--algo ddpg`"),
    (("train-push-randomization-0.75-s1",),
     "`--train-push-randomization 0.75` (training pushes x U[0.25, 1.75])"),
    (("old-default-s0", "old-default-s1", "old-default-s2"),
     "without the recipe: `--num-envs 32 --evals 5 --posture-weight 0 --set noise_scale= updates_per_step=1 "
     "preact_penalty=0`"),
)


def biped_ankle_variants(_results: dict, folder: str = BIPED_ANKLES, variants=BIPED_ANKLE_VARIANTS) -> str:
    """The ankle recipe's variants: per run its change, steps, final test and in-training tests."""
    rows = []
    for names, change in variants:
        runs = [load(f"{folder}/{n}.json") for n in names]
        if any(r is None for r in runs):
            return _missing(*(f"{folder}/{n}.json" for n in names))
        join = lambda f: ", ".join(f(r) for r in runs)  # noqa: E731
        rows.append([join(lambda r: str(r["seed"])), change, join(lambda r: f"{r['env_steps']:,}"),
                     join(lambda r: _survived(r["eval"], r["eval"]["episodes"])),
                     join(lambda r: f"{r['eval']['mean_reward']:.1f}"),
                     "; ".join(" ".join(str(e["survived"]) for e in r["evals"]) for r in runs)])
    return table(["seed", "change", "env steps", "final test survived", "study reward",
                  "in-training tests: episodes survived (of 10), in order"], rows)


# the demonstration recipe's variants (docs/biped.md): JSON files in BIPED_DEMOS and what each changes from
# `python -m experiments.biped --seeds S`
BIPED_DEMOS = "docs/biped/ankles/demos"
BIPED_DEMO_VARIANTS = (
    (("no-until-solved-s1",), "`--no-until-solved` (all 150k steps)"),
    (("q-filter-s0", "q-filter-s1", "q-filter-s2"), "`--set bc_q_filter=true` (the Q filter)"),
    (("q-filter-bc-10-s0", "q-filter-bc-10-s1", "q-filter-bc-10-s2"),
     "`--set bc_q_filter=true bc_weight=10` (the Q filter, a tenth of the cloning)"),
)


def biped_demo_variants(_results: dict) -> str:
    """The demonstration recipe's variants: as `biped_ankle_variants`, from BIPED_DEMOS."""
    return biped_ankle_variants(_results, BIPED_DEMOS, BIPED_DEMO_VARIANTS)


def biped_robustness(_results: dict, folder: str = BIPED) -> str:
    """The learned policy, the zero action and the best constant action against push magnitude."""
    path = f"{folder}/robustness-s0.json"
    d = load(path)
    if d is None:
        return _missing(path)
    n, kinds = d["test"]["episodes"], ("learned", "zero", "best_constant")
    rows = [[f"{m:g}", *(c for kind in kinds for c in (_survived(d[kind][i], n), f"{d[kind][i]['mean_reward']:.1f}"))]
            for i, m in enumerate(d["magnitudes"])]
    return table(["push (N)", f"learned (seed {d['seed']}): survived", "study reward", "zero action: survived",
                  "study reward", "best constant: survived", "study reward"], rows)


# ----------------------------------------------------------------------------- docs/deploy.md
DEPLOY = "docs/deploy/results.json"
SHIPPED_CORRIDOR_SEED = 0   # jaxnav/policies/README.md: the shipped `corridor` policy is seed 0's


def _deploy(key: str):
    def wrap(make):
        def gen(_results: dict) -> str:
            d = load(DEPLOY)
            if d is None or key not in d:
                return f"({DEPLOY}: no {key!r})"
            return make(d)
        gen.__doc__ = make.__doc__
        return gen
    return wrap


@_deploy("closed_loop")
def deploy_closed_loop(d: dict) -> str:
    """Corridor policies on the simulator's missions: the JAX policy and the same through ROS messages."""
    rows = []
    for r in d["closed_loop"]["rows"]:
        p = r["policy_seed"]
        if r["jax"] is None:   # another seed's missions: the shipped policy only
            policy = "`corridor`" + (f" (seed {p}'s)" if p == SHIPPED_CORRIDOR_SEED else f" (seed {p})")
        else:
            policy = f"`experiments.corridor --seed {p}`" + (" (shipped as `corridor`)" if p == SHIPPED_CORRIDOR_SEED else "")
        rows.append([policy, f"seed {r['missions_seed']}", "" if r["jax"] is None else _of(r["jax"]), _of(r["messages"])])
    return table(["policy", "missions", "JAX policy (`trainer.evaluate`)", "through ROS messages"], rows)


@_deploy("robotis_stage4")
def deploy_closed_loop_robotis(d: dict) -> str:
    """The ROBOTIS stage 4 DQN on its evaluation's missions."""
    r = d["robotis_stage4"]
    key = _arg(r["command"], "--key")
    return table(["policy", "missions", "JAX policy (the experiment's evaluator)", "through ROS messages"],
                 [["`robotis-stage4`", f"{r['jax']['missions']} of `PRNGKey({key})`", _of(r["jax"], "reached"),
                   _of(r["messages"])]])


@_deploy("ros2_node")
def deploy_ros2_node(d: dict) -> str:
    """The rclpy node driven over ROS 2 by the simulated robot."""
    r = d["ros2_node"]
    res, commands = r["result"], sum(r["result"]["commands"].values())
    return table(["policy", "missions", "JAX policy", "rclpy node driven by the simulated robot over ROS 2"],
                 [[f"`{_arg(r['command'], '--policy')}`", f"seed {_arg(r['command'], '--seed')}", _of(r["jax"]),
                   f"{res['success']}/{res['missions']} ({commands:,} commands)"]])


def _each(evals: list[dict]) -> str:
    texts = {f"{e['success']}/{e['missions']}" for e in evals}
    return f"{texts.pop()} each" if len(texts) == 1 else ", ".join(f"{e['success']}/{e['missions']}" for e in evals)


@_deploy("noise")
def deploy_noise(d: dict) -> str:
    """Clean training against training with robot noise, both judged on the clean task."""
    noise, clean = d["noise"], d["clean_training"]
    runs = noise["runs"]
    # clean training stops at its first 20/20 on the clean evaluation, which is its result
    clean_eval = [r["jax"] for r in d.get("closed_loop", {}).get("rows", []) if r["jax"] is not None
                  and r["policy_seed"] == r["missions_seed"]]
    clean_eval = [dict(e, missions=sum(e.values())) for e in clean_eval]
    rows = [["clean (`experiments.corridor`)", _seeds(range(len(clean["env_steps_to_solve"]))),
             _mr(clean["env_steps_to_solve"], "{:,}"), _each(clean_eval) if clean_eval else "-"],
            ["with robot noise (`experiments.deploy_noise`)", _seeds(r["seed"] for r in runs),
             _mr([r["time_to_solve"]["env_steps"] for r in runs], "{:,}"), _each([r["eval_clean"] for r in runs])]]
    return table(["training", "seeds", "env steps to 20/20 on the clean task (median, range)", "clean evaluation"], rows)


# ----------------------------------------------------------------------------- docs/robotis.md
DISCRETE = "docs/discrete"
ALGOS = {"dqn": "DQN", "qrdqn": "QR-DQN"}
ROBOTIS_PAPER = "learns the stage (no rate published)"   # the e-manual shows reward / max-Q curves only


def _robotis(stage: int) -> tuple[Optional[dict], dict]:
    """A stage's summary and its baselines (their own file, else the summary's)."""
    s = load(f"{DISCRETE}/robotis-stage{stage}-summary.json")
    b = load(f"{DISCRETE}/robotis-stage{stage}-baselines.json")
    return s, (b or {}).get("baselines") or (s or {}).get("baselines") or {}


def _rate(r: Optional[dict]) -> str:
    return "-" if not r else _pct_span(r["success_rate"], *r["success_rate_range"])


def robotis_stages(_results: dict) -> str:
    """One row per ROBOTIS stage: the default learner's success over seeds, the baselines, the goal."""
    rows, label = [], None
    for stage in (1, 2, 3, 4):
        s, base = _robotis(stage)
        if s is None:
            continue
        e = s["eval"]
        label = label or f"jaxnav {ALGOS.get(s['algo'], s['algo'])} `{s['preset']}`"
        goal = f"{e['goal']:.0%}: " + ("reached" if e["goal_reached"] else
                                       f"not reached ({e['success_rate_range'][0]:.0%} min)")
        rows.append([str(stage), ROBOTIS_PAPER, _rate(e), ", ".join(f"{p['reached']}/{p['missions']}" for p in s["per_seed"]),
                     _rate(base.get("random")), _rate(base.get("scripted")), goal])
    if not rows:
        return f"({DISCRETE}/robotis-stage*-summary.json missing)"
    return table(["stage", "paper", f"{label}: success, median [range]", "missions reached per seed", "random",
                  "scripted", "goal"], rows)


def _reachable(per_seed: list[dict]) -> str:
    v = [p["success_rate_reachable"] for p in per_seed]
    return _pct_span(statistics.median(v), min(v), max(v))


BASELINE_NAMES = {"planner": "planner: the safest search's path for the goal, replayed (it knows the map and the cylinders)"}


def robotis_stage3(_results: dict) -> str:
    """Stage 3 against the ceiling of the reachability search: all missions and the reachable ones."""
    s, base = _robotis(3)
    if s is None:
        return f"({DISCRETE}/robotis-stage3-summary.json missing)"
    e = s["eval"]
    goal = (f">= {100 * e['goal_reachable']:.0f} % of the reachable and >= {e['goal_of_ceiling']:g} x the share")
    reached = e["goal_reachable_reached"]   # both parts: on the reachable missions and against the share
    rows = [[f"jaxnav {ALGOS.get(s['algo'], s['algo'])} `{s['preset']}`, {s['env_steps_per_seed'] // 1000}k steps",
             _rate(e), _pct_span(e["success_rate_reachable"], *e["success_rate_reachable_range"]),
             _pct_span(e["reachable_share"], *e["reachable_share_range"]),
             ("reached" if reached else "not reached") + f" ({goal})"]]
    rows += [[BASELINE_NAMES.get(name, name), _rate(b), _reachable(b["per_seed"]), "the same missions", ""]
             for name, b in base.items()]
    rows.append(["any policy without the lidar noise (the reachability search)", f"{e['reachable_share']:.0%}", "100 %",
                 f"{e['ceiling_all_goals']:.0%} of all {e['reachability']['goals']} goals", ""])
    if "planner" in base:   # the safest search: what a policy can expect under the noise, at least
        pl = base["planner"]
        exp = [p["expected_success_rate"] for p in pl["per_seed"]]
        rows.append(["any policy under the lidar noise, at least (the safest search's probabilities)",
                     _pct_span(statistics.median(exp), min(exp), max(exp)), "",
                     f"{pl['mean_probability_all_goals']:.0%} over all {e['reachability']['goals']} goals", ""])
    return table(["policy", "all missions, median [range]", "reachable missions, median [range]",
                  "reachable share of the missions (the ceiling)", "goal"], rows)


def robotis_stage3_demos(_results: dict) -> str:
    """Stage 3 with the search's demonstrations beside the pure-RL default and the ceiling, per seed."""
    path = f"{DISCRETE}/robotis-stage3-demos-summary.json"
    d, (plain, _) = load(path), _robotis(3)
    if d is None or plain is None:
        return _missing(path, f"{DISCRETE}/robotis-stage3-summary.json")
    goal = "both parts: >= 90 % of the reachable and >= 0.9 x the share"

    def row(name, s):
        e = s["eval"]
        return [name, _rate(e), _pct_span(e["success_rate_reachable"], *e["success_rate_reachable_range"]),
                ", ".join(f"{p['reached']}/{p['missions']}" for p in s["per_seed"]),
                ", ".join(f"{p['reached_reachable']}/{p['reachable_missions']}" for p in s["per_seed"]),
                ("reached" if e["goal_reachable_reached"] else "not reached") + f" ({goal})"]

    dm = d["demos"]
    over = {k: v for k, v in d["agent_overrides"].items() if not k.startswith("demo_")}   # the --set beyond the flags
    sets = "".join(f" {k}={','.join(map(str, v)) if isinstance(v, list) else v}" for k, v in over.items())
    rows = [row(f"pure RL: DQN `{plain['preset']}`, {plain['env_steps_per_seed'] // 1000}k steps (the default)", plain),
            row(f"DQN `{d['preset']}`{sets} + the search's demonstrations ({dm['episodes']} episodes, {dm['transitions']:,} "
                f"transitions, {dm['distinct_goals']} goals), {d['env_steps_per_seed'] // 1000}k steps", d)]
    for name in ("robotis-stage3-demos-paths-summary.json", "robotis-stage3-demos-paths1500-summary.json",
                 "robotis-stage3-demos-short-imitation-summary.json", "robotis-stage3-demos-short-summary.json"):
        offline = load(f"{DISCRETE}/{name}")   # the offline search's paths (--demo-paths docs/discrete/robotis-stage3-*paths.json)
        if offline is None:
            continue
        dm, o_over = offline["demos"], {k: v for k, v in offline["agent_overrides"].items() if not k.startswith("demo_")}
        o_sets = "".join(f" {k}={','.join(map(str, v)) if isinstance(v, list) else v}" for k, v in o_over.items())
        obs = f" --observe {' '.join(offline['observe'])}" if offline.get("observe") else ""
        which = "safest search's short" if "short" in name else "offline search's"
        rows.append(row(f"DQN `{offline['preset']}`{o_sets}{obs} + the {which} demonstrations (`--demo-paths`, "
                        f"{dm['goals_with_path']} goals with a path; {dm['episodes']} of {dm['episodes_replayed']} episodes, "
                        f"{dm['transitions']:,} transitions, {dm['distinct_goals']} goals; "
                        f"{dm['config']['pretrain_updates']:,} pretraining updates, margin weight "
                        f"{offline['agent_overrides'].get('demo_margin_weight', 0):g} x {offline['agent_overrides'].get('demo_margin', 0):g}), "
                        f"{max(offline['env_steps_per_seed'] // 1000, 1)}k steps", offline))
    e = d["eval"]
    planner = _robotis(3)[1].get("planner")
    if planner is not None:
        rows.append([BASELINE_NAMES["planner"], _rate(planner), _reachable(planner["per_seed"]),
                     ", ".join(f"{round(p['success_rate'] * e['missions_per_seed'])}/{e['missions_per_seed']}"
                               for p in planner["per_seed"]),
                     ", ".join(f"{p['reached_reachable']}/{p['reachable_missions']}" for p in planner["per_seed"]), ""])
    rows.append(["any policy without the lidar noise (the reachability search)", f"{e['reachable_share']:.0%}", "100 %",
                 "", "", ""])
    return table(["learner", "all missions, median [range]", "reachable missions, median [range]",
                  "reached per seed (0, 1, 2)", "reachable reached per seed", "goal"], rows)


def robotis_stage3_screen(_results: dict, name: str = "robotis-stage3-screen") -> str:
    """Learner variants on stage 3 (one seed each): missions reached, collisions, timeouts, reachable ones."""
    path = f"{DISCRETE}/{name}.json"
    d = load(path)
    if d is None:
        return _missing(path)
    n, nr = d["missions"], d["reachable_missions"]
    rows = [[r["what"], f"`{r['command'].replace('python -m experiments.robotis --stage 3 ', '')}`",
             f"{r['env_steps'] // 1000}k", f"{r['reached']}/{n}", str(r["collision"]), str(r["timeout"]),
             f"{r['reached_reachable']}/{nr}"] for r in d["variants"]]
    rows += [[name, "", "", f"{round(b['success_rate'] * n)}/{n}", "", "", f"{b['reached_reachable']}/{nr}"]
             for name, b in d.get("baselines", {}).items()]
    return table(["learner (seed 0)", "options", "transitions", "reached", "collisions", "timeouts",
                  "reachable reached"], rows, align="lllrrrr")


def discrete_sample_efficiency(_results: dict) -> str:
    """Env steps to stage 1's 20/20 at one env, per learner and seed."""
    path = "benchmarks/results/discrete-sample-efficiency.json"
    d = load(path)
    if d is None:
        return _missing(path)
    n = d["missions"]
    rows = [[r["learner"], r["preset"], ", ".join("not reached" if x is None else f"{x:,}" for x in r[f"env_steps_to_{n}_of_{n}"]),
             f"{r['median']:,.0f}"] for r in d["results"]]
    return table(["learner", "preset", f"env steps to {n}/{n} (seeds {', '.join(map(str, d['seeds']))})", "median"],
                 rows, align="lllr")


# ----------------------------------------------------------------------------- docs/reward-shaping.md
def reward_shaping(name: str):
    """Every configuration of one experiments.reward_shaping summary (results[algo][reward][scenario])."""
    path = f"{DISCRETE}/{name}-summary.json"

    def gen(_results: dict) -> str:
        d = load(path)
        if d is None:
            return _missing(path)
        rows, goal = [], None
        for algo, by_reward in d["results"].items():
            for reward, by_scenario in by_reward.items():
                for scenario, r in by_scenario.items():
                    goal = r["goal"]
                    rows.append([algo, reward, scenario, f"{r['accuracy']:.1%}",
                                 f"{r['accuracy_median']:.1%} [{r['accuracy_range'][0]:.1%}, {r['accuracy_range'][1]:.1%}]",
                                 f"{r['within_0.3m']:.0%}", ", ".join(f"{x:.2f}" for x in r["final_distance"]),
                                 "reached" if r["goal_reached"] else "not reached",
                                 f"{r['study_accuracy']:.1%}: " + ("reached" if r["study_reached"] else "not reached")])
        return table(["algo", "reward", "scenario", "accuracy (mean 1 - d/d0)", "median [min, max] over seeds",
                      "within 0.3 m", "final distance per seed (m)", f"goal: >= {100 * goal:.0f} %, every seed within 0.3 m",
                      "the study's best (median)"], rows, align="lllrlr")
    return gen


STUDY_BEST = {"no_obstacle": 0.873, "obstacle": 0.745}   # the study's best accuracy (reward_shaping.md)


def _rs_cell(r: dict, reward: str = "") -> str:
    """'median [min, max] (reward), k/n within 0.3 m' for one configuration or baseline."""
    n = len(r["final_distance"])
    k = sum(d < 0.3 for d in r["final_distance"])
    lo, hi = r["accuracy_range"]
    span = f"{r['accuracy_median']:.1%}" if n == 1 else f"{r['accuracy_median']:.1%} [{lo:.1%}, {hi:.1%}]"
    return span + (f" ({reward})" if reward else "") + f", {k}/{n} within 0.3 m"


def reward_shaping_comparison(_results: dict) -> str:
    """The study beside jaxnav: the default (memory) per algo and reward, the memoryless agent's best reward
    per algo (the higher median), and the baselines; from the two reward-shaping summaries."""
    paths = [f"{DISCRETE}/reward-shaping-summary.json", f"{DISCRETE}/reward-shaping-history1-summary.json"]
    gone = _missing(*paths)
    if gone:
        return gone
    mem, h1 = load(paths[0]), load(paths[1])
    scen = ("no_obstacle", "obstacle")
    rows = [["the study (best accuracy, SB3 DQN, memoryless)"] + [f"{100 * STUDY_BEST[s]:.1f} %" for s in scen]]
    name = {"dqn": "DQN", "qrdqn": "QR-DQN"}
    for algo, by_reward in mem["results"].items():
        for reward, by_s in by_reward.items():
            label = f"jaxnav {name.get(algo, algo)}, {reward} reward" + (" (median [range] over seeds "
                                                                          f"{_seeds(mem['seeds'])})" if not rows[1:] else "")
            rows.append([label] + [_rs_cell(by_s[s]) if s in by_s else "" for s in scen])
    for algo, by_reward in h1["results"].items():
        cells = []
        for s in scen:
            best = max((r for r in by_reward if s in by_reward[r]), key=lambda r: by_reward[r][s]["accuracy_median"],
                       default=None)
            cells.append("" if best is None else _rs_cell(by_reward[best][s], best))
        rows.append([f"jaxnav {name.get(algo, algo)}, memoryless (`--history 1`), best reward"] + cells)
    for kind, label in (("random", "random policy"), ("scripted", "scripted controller (true pose)")):
        b = mem["baselines"][kind]
        rows.append([label] + [_rs_cell(b[s]) if s in b else "" for s in scen])
    return table(["", "without the box", "with the box"], rows)


def reward_shaping_history1_ablation(_results: dict) -> str:
    """The memoryless agent's recipe, one agent setting at a time (DQN, seeds 0-2)."""
    path = f"{DISCRETE}/reward-shaping-history1-ablation.json"
    d = load(path)
    if d is None:
        return _missing(path)
    rows = [[r["variant"], r["reward"], r["scenario"], ", ".join(f"{x:.2f}" for x in r["final_distance"]),
             f"{r['accuracy_median']:.1%} [{r['accuracy_range'][0]:.1%}, {r['accuracy_range'][1]:.1%}]",
             f"{round(r['within_0.3m'] * len(r['final_distance']))}/{len(r['final_distance'])}"] for r in d["runs"]]
    return table(["agent (otherwise reward-shaping-fast)", "reward", "scenario",
                  f"final distance per seed (m), seeds {_seeds(d['seeds'])}", "accuracy, median [min, max]",
                  "within 0.3 m"], rows, align="llllrr")


PAGE_TABLES: dict[str, Callable[[dict], str]] = {
    "biped-baselines": biped_baselines,
    "biped-search": biped_search,
    "biped-results": biped_results,
    "biped-robustness": biped_robustness,
    # the ankle extension (BipedConfig(ankles=True)): the same tables from docs/biped/ankles/
    "biped-ankles-baselines": lambda r: biped_baselines(r, BIPED_ANKLES),
    "biped-ankles-search": lambda r: biped_search(r, BIPED_ANKLES),
    "biped-ankles-results": lambda r: biped_results(r, BIPED_ANKLES),
    "biped-ankles-robustness": lambda r: biped_robustness(r, BIPED_ANKLES),
    "biped-ankles-variants": biped_ankle_variants,
    # the default: the ankle model learning from the hand-tuned feedback's demonstrations
    "biped-demos-results": lambda r: biped_results(r, BIPED_DEMOS, demonstrator=f"{BIPED_ANKLES}/baselines.json"),
    "biped-demos-robustness": lambda r: biped_robustness(r, BIPED_DEMOS),
    "biped-demos-variants": biped_demo_variants,
    "deploy-closed-loop": deploy_closed_loop,
    "deploy-closed-loop-robotis": deploy_closed_loop_robotis,
    "deploy-ros2-node": deploy_ros2_node,
    "deploy-noise": deploy_noise,
    "robotis": robotis_stages,
    "robotis-stage3": robotis_stage3,
    "robotis-stage3-screen": robotis_stage3_screen,
    "robotis-stage3-demos": robotis_stage3_demos,
    "robotis-stage3-demos-screen": lambda r: robotis_stage3_screen(r, "robotis-stage3-demos-screen"),
    "discrete-sample-efficiency": discrete_sample_efficiency,
    "reward-shaping": reward_shaping("reward-shaping"),
    "reward-shaping-history1": reward_shaping("reward-shaping-history1"),
    "reward-shaping-comparison": reward_shaping_comparison,
    "reward-shaping-history1-ablation": reward_shaping_history1_ablation,
}
