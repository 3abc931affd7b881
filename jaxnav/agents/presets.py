"""The studies' agent settings, written once and shared by DDPG and TD3 (`ddpg.PRESETS`, `td3.PRESETS`)."""

# The collision-avoidance study (hrse_corridor.md): 500-500-500 actor, split critic, Adam 1e-4
# for both, gamma 0.9, tau 0.01, batch 512, 1e6 buffer, one update every 5 env steps once 512
# transitions are stored, epsilon noise.
HRSE = dict(
    actor_hidden=(500, 500, 500), critic_hidden=(500, 500), critic_branch=500,
    actor_lr=1e-4, critic_lr=1e-4, gamma=0.9, tau=0.01, batch_size=512,
    buffer_size=1_000_000, learning_starts=512, update_every=5, updates_per_step=1,
    noise="epsilon", eps_start=0.9, eps_decay=0.99995)

# keras-rl's DDPGAgent as configured in the SARAH biped study: OU noise (theta 0.15, sigma 0.3,
# dt 0.01), 5000 warm-up steps, batch 32, gamma 0.9, tau 5e-3, Adam 5e-4 / 5e-3, 100k replay,
# 16-32-32 tanh nets. The critic's output stays linear: a tanh head would cap Q at 1 for
# rewards of +-100.
KERAS_RL = dict(
    actor_hidden=(16, 32, 32), critic_hidden=(16, 32, 32), activation="tanh",
    actor_lr=5e-4, critic_lr=5e-3, gamma=0.9, tau=5e-3, batch_size=32,
    buffer_size=100_000, learning_starts=5000, update_every=1, updates_per_step=1,
    noise="ou", ou_theta=0.15, ou_sigma=0.3, ou_dt=0.01)

# Thousands of envs on a 2-core CPU, after FastTD3 (algorithms.md) shrunk to what 2 cores update
# quickly. Measured on the corridor: the env step (~50 us per robot) dominates, so data is cheap
# relative to updates only up to a point. Per-env sigma in [0.05, 0.5] redrawn per episode;
# batch 1024 and 2 updates per vector step, i.e. a replay ratio of 2048 / num_envs samples per
# new transition (4 at the default 512 envs). gamma 0.9 as in the study: with its always-negative
# laser term, gamma 0.97 made crashing (-200, terminal) worth more than living and the agent
# learned to crash or stop. LayerNorm critic and normalised inputs (distance is in metres, lidar
# in [0, 1]); reward x 0.1 keeps Q near O(1-10) under +100 / -200 events. TD3 adds clipped
# double Q, smoothing 0.2 / 0.5 and policy delay 2 (its defaults).
PARALLEL = dict(
    actor_hidden=(256, 256), critic_hidden=(256, 256), layer_norm=True,
    actor_lr=3e-4, critic_lr=3e-4, gamma=0.9, tau=0.05, batch_size=1024,
    buffer_size=1_000_000, learning_starts=8192, update_every=1, updates_per_step=2,
    normalize_obs=True, max_grad_norm=10.0, reward_scale=0.1,
    noise="gaussian", sigma_min=0.05, sigma_max=0.5)

# What solves the corridor and the maze in minutes (docs/corridor.md): `parallel` with gamma 0.99 (0.9 is
# myopic: the robot stops short of the obstacles instead of steering round them toward targets 11-16 m away),
# 3-step returns (truncation-aware: bootstrap through time limits, stop at terminations) that carry the
# arrival bonus back faster, 128-wide nets (faster updates on 2 cores), and for TD3 the mean of the two target
# critics instead of their min (the min with narrow nets flattened Q and froze the actor). Train with episodes
# long enough to reach the targets (experiments.corridor: 1000 steps).
PARALLEL_NSTEP = dict(PARALLEL, actor_hidden=(128, 128), critic_hidden=(128, 128), gamma=0.99, n_step=3)

ACTOR_CRITIC = {"hrse": HRSE, "keras_rl": KERAS_RL, "parallel": PARALLEL, "parallel_nstep": PARALLEL_NSTEP}
# TD3's own variants of the shared presets (fields DDPG does not have)
TD3_ONLY = {"parallel_nstep": dict(PARALLEL_NSTEP, clipped_double_q=False)}
# parallel_nstep with distributional critics (C51, as FastTD3): 101 atoms on [-100, 100] in
# reward_scale units (the corridor's returns x 0.1 stay inside: a crash is -20, an arrival +10, q_mean
# of stuck runs about -35). Outcomes near obstacles are bimodal (arrive or crash), which a scalar critic
# averages away; measured on seed 1, which TD3 parallel_nstep never solved in 2M steps, it solved in 246k
# (docs/corridor.md). Not a study's default: the corridor's recipe is DDPG
# parallel_nstep with the angle input (experiments.recipes), which solved seeds 0-4 in fewer env steps.
TD3_ONLY["parallel_c51"] = dict(TD3_ONLY["parallel_nstep"], num_atoms=101, v_min=-100.0, v_max=100.0)
