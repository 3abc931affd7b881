"""Worker for tests/test_distributed.py: a tiny seeded TD3 run on the corridor, parameters to an .npz.

    python tests/distributed_worker.py OUT.npz DEVICES [--forced N] [--reference REF.npz]
                                       [--process I --processes P --port PORT]

DEVICES: 0 = the plain single-device path (`train(devices=None)`), n >= 1 = a mesh of the first
n global devices. --forced N exposes N CPU devices in this process; --process/--processes/--port
start `jax.distributed` over loopback (all processes together hold the global batch).
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

NUM_ENVS, BATCH, CHUNK_STEPS, CHUNKS = 16, 32, 4, 3
SMALL = dict(actor_hidden=(16, 16), critic_hidden=(16, 16), batch_size=BATCH, buffer_size=512,
             learning_starts=64, random_steps=32)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("devices", type=int)
    ap.add_argument("--forced", type=int, default=1)
    ap.add_argument("--process", type=int, default=None)
    ap.add_argument("--processes", type=int, default=1)
    ap.add_argument("--port", type=int, default=0)
    ap.add_argument("--reference", default=None, help="first the plain single-device run, into this .npz")
    a = ap.parse_args()
    from jaxnav.trainer import distributed
    distributed.set_host_device_count(a.forced)
    if a.process is not None:
        distributed.initialize(f"127.0.0.1:{a.port}", a.processes, a.process)
    import jax
    import numpy as np

    import jaxnav
    from jaxnav import agents
    from jaxnav.trainer import TrainConfig, train

    env = jaxnav.make("corridor", **{"lidar.num_beams": 8})
    acfg = agents.make_config("td3", "parallel", **SMALL)
    # evaluated after every chunk on missions too short to reach a target, with restart_after=2: the
    # agent restarts after chunk 2, so a restart of a sharded (and a multi-process) carry is covered
    tcfg = TrainConfig(algo="td3", preset="parallel", num_envs=NUM_ENVS, chunk_steps=CHUNK_STEPS,
                       total_steps=NUM_ENVS * CHUNK_STEPS * CHUNKS, seed=5, eval_every=1, eval_missions=2,
                       eval_steps=3, restart_after=2)
    for out, devices in ([(a.reference, None)] if a.reference else []) + [(a.out, a.devices or None)]:
        res = train(env, tcfg, acfg, progress=False, tensorboard=False, devices=devices)
        agent = distributed.gather(res.carry.agent)
        leaves = {f"p{i}": np.asarray(x) for i, x in enumerate(jax.tree.leaves(agent))}
        obs = res.carry.env_state.obs
        np.savez(out, **leaves, critic_loss=np.array([h["critic_loss"] for h in res.history]),
                 updates=np.array(int(res.carry.updates)), devices=np.array(len(jax.devices())),
                 restarts=np.array([h["restarts"] for h in res.history]),
                 processes=np.array(jax.process_count()),
                 obs_spec=np.array(str(getattr(obs.sharding, "spec", ""))),
                 local_envs=np.array(sum(s.data.shape[0] for s in obs.addressable_shards)))


if __name__ == "__main__":
    main()
