"""Figures of a run: learning curves from metrics.csv rows and top-down evaluation trajectories."""
from __future__ import annotations

import os

import numpy as np

# colours of the common outcome names; others cycle through matplotlib's defaults
_COLORS = {"success": "tab:green", "collision": "tab:red", "timeout": "0.5", "survived": "tab:green",
           "fell": "tab:red"}


def _agg():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _color(name, i):
    return _COLORS.get(name, f"C{i % 10}")


def plot_curves(rows: list, out_dir: str, title: str, outcome_names) -> None:
    """reward_curve.png (episode return, outcome rates, reward per step) and q_curve.png (where
    the rows hold q_mean) against env steps."""
    plt = _agg()
    steps = np.array([float(r["env_steps"]) for r in rows])

    def col(k):
        return np.array([float(r[k]) if r.get(k) not in ("", None) else np.nan for r in rows])

    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    ax[0].plot(steps, col("ep_return"), label="episode return")
    ax[0].set_xlabel("env steps")
    ax[0].set_ylabel("mean return of episodes ended in chunk")
    ax[0].set_title(title)
    ax2 = ax[0].twinx()
    for i, name in enumerate(outcome_names):
        ax2.plot(steps, col(f"{name}_rate"), color=_color(name, i), alpha=0.7, label=name)
    ax2.set_ylim(0, 1)
    ax2.set_ylabel("share of episodes")
    ax2.legend(loc="lower right", fontsize=8)
    ax[1].plot(steps, col("step_reward"))
    ax[1].set_xlabel("env steps")
    ax[1].set_ylabel("mean reward per step")
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, "reward_curve.png"), dpi=110)
    plt.close(fig)

    if rows and "q_mean" in rows[0]:
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.plot(steps, col("q_mean"))
        ax.set_xlabel("env steps")
        ax.set_ylabel("mean Q of sampled batches")
        ax.set_title(title)
        fig.tight_layout()
        fig.savefig(os.path.join(out_dir, "q_curve.png"), dpi=110)
        plt.close(fig)


def plot_trajectories(env, result: dict, path: str, title: str = "") -> bool:
    """Top-down evaluation trajectories coloured by outcome, over the env's world outline
    (`world_outline(ax)`). Returns whether the world was drawn."""
    plt = _agg()
    if isinstance(env, str):
        import jaxnav
        env = jaxnav.make(env)
    fig, ax = plt.subplots(figsize=(8, 7))
    outline = getattr(env, "world_outline", None)
    drew_world = bool(outline(ax)) if outline is not None else False
    names = result.get("outcome_names") or sorted(set(result["outcomes"]))
    colors = {n: _color(n, i) for i, n in enumerate(names)}
    goal = result.get("goal")
    trajs = result.get("_trajectories") or []
    for tr, oc in zip(trajs, result["outcomes"]):
        ax.plot(tr[:, 0], tr[:, 1], color=colors[oc], lw=1.2, alpha=0.9)
        # x: an event that is not the goal (a collision, a fall); the last name is the "otherwise" outcome
        ax.plot(tr[-1, 0], tr[-1, 1], "x" if oc not in (goal, names[-1]) else ".", color=colors[oc])
    for n in names:  # one legend entry per outcome, with its count (x: ended by a non-goal event)
        count = sum(oc == n for oc in result["outcomes"])
        marker = "x" if n not in (goal, names[-1]) else "."
        ax.plot([], [], color=colors[n], lw=1.2, marker=marker, label=f"{n} ({count})")
    if trajs:
        ax.plot(trajs[0][0, 0], trajs[0][0, 1], "ko", ms=6, label="start")
    tg = result.get("_targets")
    if tg is not None:
        ax.scatter(tg[:, 0], tg[:, 1], marker="*", s=90, c="gold", edgecolors="k", zorder=5, label="targets")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or ", ".join(f"{result[n]}/{result['missions']} {n}" for n in names))
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return drew_world
