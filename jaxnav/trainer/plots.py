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


def _smooth(y, k):
    """Trailing moving average over k points, NaN-aware (chunks without ended episodes)."""
    out = np.full(len(y), np.nan)
    for i in range(len(y)):
        w = y[max(0, i - k + 1): i + 1]
        w = w[np.isfinite(w)]
        if len(w):
            out[i] = w.mean()
    return out


def _raw_and_smoothed(ax, steps, y, color, label):
    """The raw per-chunk values faint, their moving average on top (both in the legend)."""
    k = max(1, len(y) // 20)
    marker = "o" if len(y) <= 30 else None   # few chunks (or one with ended episodes): still visible
    if k > 1:
        ax.plot(steps, y, color=color, alpha=0.3, lw=0.8, marker=marker, ms=3, label=f"{label} (per chunk)")
        ax.plot(steps, _smooth(y, k), color=color, lw=1.8, label=f"{label} ({k}-chunk mean)")
    else:
        ax.plot(steps, y, color=color, lw=1.5, marker=marker, ms=4, label=label)
    if len(steps):
        ax.set_xlim(0, float(np.max(steps)) * 1.02)   # the whole run, even where a curve has gaps


def plot_curves(rows: list, out_dir: str, title: str, outcome_names) -> None:
    """reward_curve.png (episode return, outcome rates, reward per step) and q_curve.png (where
    the rows hold q_mean) against env steps. One seed's run: every curve is labelled, the rates
    keep their full 0..1 range visible, each panel has a title."""
    plt = _agg()
    steps = np.array([float(r["env_steps"]) for r in rows])

    def col(k):
        return np.array([float(r[k]) if r.get(k) not in ("", None) else np.nan for r in rows])

    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
    _raw_and_smoothed(ax[0], steps, col("ep_return"), "C0", "episode return")
    ax[0].set_xlabel("env steps")
    ax[0].set_ylabel("mean return of the training episodes ended in a chunk")
    ax[0].set_title(f"{title}\ntraining episodes: return and outcomes", fontsize=10)
    ax2 = ax[0].twinx()
    for i, name in enumerate(outcome_names):
        ax2.plot(steps, col(f"{name}_rate"), color=_color(name, i), alpha=0.8, lw=1.2, label=f"{name} share",
                 marker="." if len(rows) <= 30 else None)
    ax2.set_ylim(-0.03, 1.03)   # a rate of 0 or 1 stays visible, not on the frame
    ax2.set_ylabel("share of episodes")
    h0, l0 = ax[0].get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax2.legend(h0 + h2, l0 + l2, loc="upper left", fontsize=7, framealpha=0.8)
    _raw_and_smoothed(ax[1], steps, col("step_reward"), "C1", "reward per step")
    ax[1].set_xlabel("env steps")
    ax[1].set_ylabel("mean reward per env step")
    ax[1].set_title("reward per env step (all envs, whole chunk)", fontsize=10)
    ax[1].legend(loc="lower right", fontsize=7)
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, "reward_curve.png"), dpi=110)
    plt.close(fig)

    if rows and "q_mean" in rows[0]:
        fig, ax = plt.subplots(figsize=(6, 4))
        _raw_and_smoothed(ax, steps, col("q_mean"), "C2", "mean Q")
        ax.set_xlabel("env steps")
        ax.set_ylabel("mean Q of sampled batches")
        ax.set_title(f"{title}\ncritic: mean Q of sampled batches", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=7)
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
    ax.set_title(title or ", ".join(f"{result[n]}/{result['missions']} {n}" for n in names), fontsize=10)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return drew_world
