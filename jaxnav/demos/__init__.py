"""Human and scripted demonstrations: ROS 2 MCAP recordings in, transitions out.

| module      | what                                                                  |
|-------------|-----------------------------------------------------------------------|
| `load`      | `load(paths, env)`: MCAP / rosbag2 / .mat files -> `jaxnav.replay.Transition` |
| `mcap_io`   | `DemoWriter`, `read_recording`: the MCAP layout (rosbag2-compatible)    |
| `convert`   | recordings -> per-step arrays on the env's control grid                 |
| `observe`   | ROS messages (LaserScan, Odometry, PoseStamped) -> the env's observation in NumPy (shared with `jaxnav.ros2`) |
| `envspec`   | what loading and recording need from an env, taken from the env         |
| `record`    | `EpisodeRecorder`: env steps into a DemoWriter                          |
| `mat`       | the collision-avoidance study's human data (.mat) and its MCAP converter |
| `expert`    | a scripted gap-following demonstrator (`python -m jaxnav.demos.expert`) |
| `teleop`    | drive an env from the keyboard and record it (`python -m jaxnav.demos.teleop`) |
| `rosmsg`, `fastcdr` | ROS 2 message definitions and a fast CDR decoder               |
Importing the package loads no JAX (the ROS 2 node on a robot uses these modules).
"""
from jaxnav.demos.load import load
from jaxnav.demos.mcap_io import (DemoFileError, DemoFileNotFoundError, DemoWriter, Recording,
                                   read_recording)

__all__ = ["DemoFileError", "DemoFileNotFoundError", "DemoWriter", "Recording", "load", "read_recording"]
