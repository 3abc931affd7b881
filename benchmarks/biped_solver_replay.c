// The biped's per-env stepping sequences, replayed in C for deterministic instruction counts
// (README "Biped balance", Throughput: why native physics carries the exact float64 state).
// 32 envs x 4 control steps x 10 mj_step of models/robots/sarah.xml at rest (2 s settled, zero
// controls: benchmarks/biped.py's workload); prints the mean solver iterations per mj_step.
// Build and count (MJ = the mujoco wheel's folder, python -c "import mujoco,os;print(os.path.dirname(mujoco.__file__))"):
//   gcc -O2 -g benchmarks/biped_solver_replay.c -I$MJ/include $MJ/libmujoco.so.4.0.1 -Wl,-rpath,$MJ -o /tmp/replay -lm
//   valgrind --tool=callgrind --callgrind-out-file=/tmp/cg.out --toggle-collect='scen_*' /tmp/replay models/robots/sarah.xml
//   callgrind_annotate /tmp/cg.out | grep scen_
// Measured 2026-12-17: A 113.66M, B_f32_cold 122.84M, C_f64_warm 113.90M, D_f64_cold 114.49M, E_f32_warm 122.83M.
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <mujoco/mujoco.h>
static mjModel* m; static int ns, nsw, N = 32, C = 4, SUB = 10; static double *s0; static long niter;
static void step_sub(mjData* d) { for (int t = 0; t < SUB; ++t) { mju_zero(d->ctrl, m->nu); mj_step(m, d); niter += d->solver_niter[0]; } }
// A: bare continuous (rollout semantics: state set, warmstart zeroed once, C*SUB steps)
void scen_A(mjData* d) { for (int i = 0; i < N; ++i) { mj_setState(m, d, s0, mjSTATE_FULLPHYSICS); mju_zero(d->qacc_warmstart, m->nv); for (int c = 0; c < C; ++c) step_sub(d); } }
// per-control-step reset with state stored as f32 / f64, warm start zeroed / carried (as f32 / f64)
static void chunked(mjData* d, int f32, int warm) {
  double* buf = malloc(sizeof(double) * nsw);
  for (int i = 0; i < N; ++i) {
    mj_setState(m, d, s0, mjSTATE_FULLPHYSICS); mju_zero(d->qacc_warmstart, m->nv);
    mj_getState(m, d, buf, mjSTATE_FULLPHYSICS | mjSTATE_WARMSTART);
    for (int c = 0; c < C; ++c) {
      if (f32) for (int k = 0; k < nsw; ++k) buf[k] = (float)buf[k];
      mj_setState(m, d, buf, mjSTATE_FULLPHYSICS | mjSTATE_WARMSTART);
      if (!warm) mju_zero(d->qacc_warmstart, m->nv);
      step_sub(d);
      mj_getState(m, d, buf, mjSTATE_FULLPHYSICS | mjSTATE_WARMSTART);
    }
  }
  free(buf);
}
void scen_B_f32_cold(mjData* d) { chunked(d, 1, 0); }
void scen_C_f64_warm(mjData* d) { chunked(d, 0, 1); }
void scen_D_f64_cold(mjData* d) { chunked(d, 0, 0); }
void scen_E_f32_warm(mjData* d) { chunked(d, 1, 1); }
int main(int argc, char** argv) {
  char err[1000]; m = mj_loadXML(argv[1], 0, err, 1000); if (!m) { printf("%s\n", err); return 1; }
  mjData* d = mj_makeData(m);
  for (int t = 0; t < 400; ++t) mj_step(m, d);
  ns = mj_stateSize(m, mjSTATE_FULLPHYSICS); nsw = mj_stateSize(m, mjSTATE_FULLPHYSICS | mjSTATE_WARMSTART);
  s0 = malloc(sizeof(double) * ns); mj_getState(m, d, s0, mjSTATE_FULLPHYSICS);
  printf("ns %d nsw %d nv %d\n", ns, nsw, m->nv);
  void (*f[])(mjData*) = {scen_A, scen_B_f32_cold, scen_C_f64_warm, scen_D_f64_cold, scen_E_f32_warm};
  const char* names[] = {"A", "B_f32_cold", "C_f64_warm", "D_f64_cold", "E_f32_warm"};
  for (int k = 0; k < 5; ++k) { niter = 0; f[k](d); printf("%s mean solver iterations per mj_step %.3f\n", names[k], (double)niter / (N * C * SUB)); }
  return 0;
}
