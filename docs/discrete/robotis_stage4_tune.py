"""Stage-4 rows of robotis_ablation.jsonl (session 4): `PYTHONPATH=$PWD python docs/discrete/robotis_stage4_tune.py STEPS CHUNK NAME..`
(appends to scratch/ablate.jsonl); configurations below, on top of the `robotis` preset as in robotis_ablation.py."""
import sys, json
sys.path.insert(0, "docs/discrete")
from robotis_ablation import run, SB3LIKE
steps = int(sys.argv[1]); chunk = int(sys.argv[2])
C = {
 "sb3like": dict(SB3LIKE, exploration_steps=steps // 10),
 "sb3like-lrdecay": dict(SB3LIKE, exploration_steps=steps // 10, lr_end=1e-5, lr_decay_steps=steps),
 "fast": dict(online_bootstrap_steps=0, eps_schedule="linear", exploration_steps=steps // 10),
 "fast-lrdecay": dict(online_bootstrap_steps=0, eps_schedule="linear", exploration_steps=steps // 10, lr_end=1e-5, lr_decay_steps=steps),
 "sb3like-double": dict(SB3LIKE, exploration_steps=steps // 10, double=True),
 "sb3like-double-lrdecay": dict(SB3LIKE, exploration_steps=steps // 10, double=True, lr_end=1e-5, lr_decay_steps=steps),
 "sb3like-rs01": dict(SB3LIKE, exploration_steps=steps // 10, reward_scale=0.01),
 "sb3like-rs1": dict(SB3LIKE, exploration_steps=steps // 10, reward_scale=0.1),
}
for name in sys.argv[3:]:
    run(f"s4-{name}-{steps//1000}k", C[name], steps=steps, stage=4, chunk=chunk)
