"""Deprecated alias of `jaxnav.trainer`, kept for one release so code written against the old
module keeps running: import from `jaxnav.trainer` (and `jaxnav.trainer.loop` for the loop)."""
import warnings

from jaxnav.trainer import (CHECKPOINT, Carry, TrainConfig, TrainResult, check_configs, evaluate,  # noqa: F401
                            load_checkpoint, plot_trajectories, read_meta, run_seeds, save_checkpoint, train)

warnings.warn("jaxnav.train is deprecated: use jaxnav.trainer", DeprecationWarning, stacklevel=2)
