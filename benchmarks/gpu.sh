#!/usr/bin/env bash
# Throughput and training benchmarks on one NVIDIA GPU, in under 10 minutes.
#
#   bash benchmarks/gpu.sh [OUT_DIR]          # default benchmarks/results/gpu
#
# Installs the `gpu` extra (jax[cuda12], pinned to the project's jax) into the active Python
# (or $PYTHON), checks that JAX sees a GPU, then runs with JAX_PLATFORMS=cuda:
#   1. benchmarks.scaling --no-train at 4096 and 65536 envs (env steps/s, both noise draws)
#   2. benchmarks.scaling (TD3 training loop at 4096 envs, 1 device)
#   3. benchmarks.training --algos td3 --sizes 1024,4096,16384
# Each step is bounded by `timeout` so the whole script stays under 10 minutes.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python}
OUT=${1:-benchmarks/results/gpu}
mkdir -p "$OUT"
if [ "${SKIP_INSTALL:-0}" != 1 ]; then
  "$PYTHON" -m pip install -q -e '.[gpu]'
fi
export JAX_PLATFORMS=cuda
export XLA_PYTHON_CLIENT_PREALLOCATE=false   # several processes in turn; do not grab 75 % each
"$PYTHON" - <<'PY'
import jax
devs = jax.devices()
assert devs and devs[0].platform == "gpu", f"no GPU visible to JAX: {devs}"
print("JAX", jax.__version__, "devices:", devs)
PY
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader || true
N=$("$PYTHON" -c "import jax; print(len(jax.devices()))")
DEVS=1; [ "$N" -ge 2 ] && DEVS="1,$N"
t0=$SECONDS
timeout 180 "$PYTHON" -m benchmarks.scaling --no-train --devices "$DEVS" --num-envs 4096 --name gpu-env-4096 --out "$OUT"
timeout 180 "$PYTHON" -m benchmarks.scaling --no-train --devices "$DEVS" --num-envs 65536 --name gpu-env-65536 --out "$OUT"
timeout 150 "$PYTHON" -m benchmarks.scaling --draws table --devices "$DEVS" --num-envs 4096 --name gpu-train-4096 --out "$OUT" \
  || echo "scaling train rows failed or timed out (see above)"
timeout 150 "$PYTHON" -m benchmarks.training --algos td3 --sizes 1024,4096,16384 --name gpu-training --out "$OUT" \
  || echo "training rows failed or timed out (see above)"
echo "done in $((SECONDS - t0)) s; results in $OUT"
