"""The run's figures read without the code: every curve in a legend, rates of 0 and 1 inside
the frame, a title on every panel (reward_curve.png, q_curve.png, trajectories legend)."""
import matplotlib
import numpy as np

matplotlib.use("Agg")
from matplotlib.figure import Figure  # noqa: E402

from jaxnav.trainer import plots  # noqa: E402


def _rows(n=60):
    rng = np.random.default_rng(0)
    return [{"env_steps": 1000 * (i + 1), "ep_return": float(rng.normal(i, 5)), "success_rate": 0.0,
             "collision_rate": 1.0 if i < 10 else 0.5, "timeout_rate": 0.0 if i < 10 else 0.5,
             "step_reward": float(rng.normal()), "q_mean": float(i)} for i in range(n)]


def test_reward_and_q_curves_have_legends_titles_and_unclipped_rates(tmp_path, monkeypatch):
    figs = {}
    orig = Figure.savefig

    def keep(self, path, *a, **k):
        figs[str(path).rsplit("/", 1)[-1]] = self
        return orig(self, path, *a, **k)

    monkeypatch.setattr(Figure, "savefig", keep)
    plots.plot_curves(_rows(), str(tmp_path), "corridor td3/parallel x512", ("success", "collision", "timeout"))
    left, right, twin = figs["reward_curve.png"].axes
    labels = [t.get_text() for t in twin.get_legend().get_texts()]
    assert any(lb.startswith("episode return") for lb in labels)
    assert {"success share", "collision share", "timeout share"} <= set(labels)
    lo, hi = twin.get_ylim()
    assert lo < 0 and hi > 1            # a crash rate of 1.0 is not drawn on the frame
    assert left.get_title() and right.get_title()
    assert right.get_legend() is not None
    (q,) = figs["q_curve.png"].axes
    assert q.get_title() and q.get_legend() is not None
    assert (tmp_path / "reward_curve.png").read_bytes()[:4] == b"\x89PNG"


def test_trajectory_map_names_each_outcome_once_with_its_count(tmp_path, monkeypatch):
    figs = {}
    orig = Figure.savefig

    def keep(self, path, *a, **k):
        figs["map"] = self
        return orig(self, path, *a, **k)

    monkeypatch.setattr(Figure, "savefig", keep)

    class NoWorld:
        pass

    line = np.stack([np.linspace(0, 1, 5), np.zeros(5)], -1)
    result = {"outcome_names": ["success", "collision", "timeout"], "goal": "success", "missions": 3,
              "outcomes": ["success", "success", "collision"], "success": 2, "collision": 1, "timeout": 0,
              "_trajectories": [line, line + 1, line - 1], "_targets": np.ones((3, 2))}
    plots.plot_trajectories(NoWorld(), result, str(tmp_path / "t.png"), title="t")
    labels = [t.get_text() for t in figs["map"].axes[0].get_legend().get_texts()]
    assert labels == ["success (2)", "collision (1)", "timeout (0)", "start", "targets"]
