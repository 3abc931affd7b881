"""The "Extending jaxnav" example (docs/extending.md), run as written: a toy task with a discrete action
space and a toy agent, each one file plus one register line, trained through the real trainer."""
import pathlib
import re
import sys

import numpy as np
import pytest

import jaxnav
from jaxnav import agents, trainer

PAGE = pathlib.Path(__file__).resolve().parents[1] / "docs" / "extending.md"


def _blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", PAGE.read_text(), re.S)


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    """The page's files written out as modules, its usage block run; unregistered afterwards."""
    blocks = _blocks()
    files = {b.splitlines()[0].lstrip("# ").strip(): b for b in blocks if b.startswith("# toy_")}
    assert set(files) == {"toy_line.py", "toy_q.py"}
    folder = tmp_path_factory.mktemp("extending")
    for name, code in files.items():
        (folder / name).write_text(code)
    sys.path.insert(0, str(folder))
    try:
        import toy_line  # noqa: F401  (its register line adds "toy-line")
        usage = next(b for b in blocks if not b.startswith("# toy_"))
        scope = {}
        exec(compile(usage, "docs/extending.md", "exec"), scope)
        yield scope
    finally:
        jaxnav.envs.unregister("toy-line")
        agents.unregister("toy-q")
        sys.path.remove(str(folder))
        for mod in ("toy_line", "toy_q"):
            sys.modules.pop(mod, None)


def test_toy_task_and_agent_train_through_the_real_trainer(example):
    res, ev = example["res"], example["ev"]
    assert len(res.history) == 4  # a few chunks
    first, last = res.history[0], res.history[-1]
    for col in ("reached_rate", "fell_rate", "timeout_rate", "reached_events", "fell_events", "loss", "q_mean",
                "q_max", "buffer_size"):
        assert col in res.columns, col
    assert "success_rate" not in res.columns and "eps" not in res.columns  # the task's and the agent's names only
    assert last["reached_rate"] > 0.9 and last["reached_rate"] > first["reached_rate"]
    assert ev["reached"] == ev["missions"] == 10 and ev["outcomes"] == ["reached"] * 10
    assert ev["mean_reached_time_s"] == pytest.approx(3.0)  # three steps right from the middle cell
    assert res.carry.replay.data.action.dtype == np.int32  # integer actions in replay


def test_discrete_warmup_draws_from_the_action_space(example):
    env = jaxnav.make("toy-line")
    acfg = agents.make_config("toy-q", "default", random_steps=16 * 50, learning_starts=16 * 51)
    res = trainer.train(env, trainer.TrainConfig(algo="toy-q", preset="default", num_envs=16, total_steps=16 * 50,
                                                 chunk_steps=50), acfg, progress=False)
    actions = np.asarray(res.carry.replay.data.action[:int(res.carry.replay.size)])
    # uniform warm-up over Discrete(3): every action about a third of the time, the agent never asked
    counts = np.bincount(actions, minlength=3) / len(actions)
    assert np.all(np.abs(counts - 1 / 3) < 0.06) and res.history[-1]["updates"] == 0


def test_wrong_kind_of_agent_fails_before_compile(example):
    class Boom(type(jaxnav.make("toy-line"))):
        def reset(self, rng):
            raise AssertionError("env used before the spaces were checked")

    tcfg = trainer.TrainConfig(algo="ddpg", preset="parallel", num_envs=4, total_steps=100, chunk_steps=5)
    with pytest.raises(ValueError, match=r"ddpg needs a continuous \(Box\).*Discrete\(3\)"):
        trainer.train(Boom(), tcfg, agents.make_config("ddpg", "parallel", buffer_size=1000, batch_size=8, learning_starts=8),
                      progress=False)
    tcfg = trainer.TrainConfig(algo="toy-q", preset="default", num_envs=4, total_steps=100, chunk_steps=5)
    with pytest.raises(ValueError, match=r"toy-q needs a discrete \(Discrete\).*Box"):
        trainer.train(jaxnav.make("corridor"), tcfg, progress=False)
