"""Names of the `state.info` entries that envs, wrappers and the trainer share.

Set by the env (every jaxnav env):
    TERMINATED  float 0/1: this step reached a terminal state (do not bootstrap through it)
    TRUNCATED   float 0/1: this step ended the episode otherwise (time limit; bootstrap through it)
    RNG         the env's own key: every reset and per-step draw comes from it

Set by the wrappers of `jaxnav.envs.wrappers`:
    STEPS       int: steps since the episode's reset (TimeLimit)
    TRUNCATION  brax's name for TRUNCATED (TimeLimit, and brax's EpisodeWrapper)
    NEXT_OBS    the observation this step reached, before any auto-reset (FreshAutoReset): what
                replay stores as s'
Set by brax's wrappers: EPISODE_DONE, EPISODE_METRICS.

An auto-reset keeps TRANSITION_KEYS from the step (they describe the transition just taken,
or belong to a wrapper) and takes every other entry from the fresh episode.
"""
TERMINATED = "terminated"
TRUNCATED = "truncated"
RNG = "rng"
STEPS = "steps"
TRUNCATION = "truncation"
NEXT_OBS = "next_obs"
EPISODE_DONE = "episode_done"
EPISODE_METRICS = "episode_metrics"

TRANSITION_KEYS = (TERMINATED, TRUNCATED, TRUNCATION, EPISODE_DONE, EPISODE_METRICS, NEXT_OBS)
