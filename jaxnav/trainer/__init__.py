"""The task-agnostic off-policy trainer: jitted collect-and-update chunks over a batch of envs.

| module          | what                                                                 |
|-----------------|----------------------------------------------------------------------|
| `config`        | `TrainConfig`, the checks before compile, the chunk schedule          |
| `loop`          | `Loop` (static pieces), `Carry`, `init`, `make_chunk`: the jitted loop, no I/O |
| `run`           | `train` (one seed: logs, checkpoints, exact resume), `run_seeds` (vmapped seeds) |
| `checkpoint`    | the carry as .npz + JSON header                                       |
| `records`       | per-chunk rows, metrics.csv, TensorBoard, the progress bar            |
| `evaluate`      | deterministic evaluation named by the task's outcomes                 |
| `plots`         | learning curves and evaluation trajectories                          |

The trainer reads the task from the env (`observation_space`, `action_space`, `outcomes`,
`episode_length`), the schedule from the agent's config (`jaxnav.agents.base.OffPolicyConfig`)
and everything it logs from the agent (`update` info, `metrics`) and the task's outcomes.
"""
from jaxnav.trainer.checkpoint import CHECKPOINT, read_meta
from jaxnav.trainer.checkpoint import load as load_checkpoint
from jaxnav.trainer.checkpoint import save as save_checkpoint
from jaxnav.trainer.config import Schedule, TrainConfig, check_configs, schedule
from jaxnav.trainer.evaluate import evaluate
from jaxnav.trainer.loop import Carry, Loop, init, make_chunk, make_loop
from jaxnav.trainer.plots import plot_curves, plot_trajectories
from jaxnav.trainer.run import SeedsResult, TrainResult, run_seeds, train

__all__ = ["TrainConfig", "Schedule", "schedule", "check_configs", "Loop", "Carry", "make_loop", "init",
           "make_chunk", "train", "TrainResult", "run_seeds", "SeedsResult", "evaluate", "plot_curves",
           "plot_trajectories", "CHECKPOINT", "read_meta", "save_checkpoint", "load_checkpoint"]
