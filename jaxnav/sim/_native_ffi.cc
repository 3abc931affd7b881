// jaxnav native physics as an XLA FFI custom call (jaxnav/sim/native.py, backend "ffi").
//
// One call steps a batch of MuJoCo states by `substeps` mj_step calls under constant controls, on
// a persistent pool of threads (the calling XLA thread and nthread - 1 workers started once per
// process), each thread owning one mjData per registered model; the mjModel is copied into C once
// (jaxnav_native_create) and named by an integer handle attribute.
//
// The state of an env comes in two forms: its float32 view (mjSTATE_FULLPHYSICS, what the JAX side
// reads and may change) and the exact float64 state the engine left (the same FULLPHYSICS values,
// as uint32 pairs holding the float64 bits). An env starts from the exact state when its float32
// view is that state rounded to float32 (nothing changed it on the JAX side), else from the float32
// view (a reset, or a state set by hand): so a chain of control steps is one float64 MuJoCo run,
// as a bare mujoco.rollout is, and not one rounded to float32 at every control step (the rounding
// cost the solver ~8 % more instructions on the biped at rest: the peer's converged solves need 0
// iterations, a rounded state 1).
// The per-env sequence is otherwise mujoco.rollout's (the callback backend): mj_setState
// (FULLPHYSICS), qacc_warmstart = 0, warning counters cleared, then per physics step: stop if a
// warning was raised (the state stays as it is, as rollout does), ctrl set, mj_step. Outputs: the
// last state (float32 view and exact bits) and d->sensordata after the last mj_step, in float32.
//
// Built on first use by jaxnav/sim/native.py with the system g++ against the XLA FFI headers
// (jax.ffi.include_dir()) and the libmujoco of the mujoco wheel; cached per source hash.

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <condition_variable>
#include <cstdint>
#include <cstring>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <mujoco/mujoco.h>

#include "xla/ffi/api/ffi.h"

namespace ffi = xla::ffi;

namespace {

// ------------------------------------------------------------------ persistent thread pool
class Pool {
 public:
  explicit Pool(int nthread) {
    for (int i = 1; i < nthread; ++i) workers_.emplace_back([this, i] { Loop(i); });
  }
  ~Pool() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      stop_ = true;
    }
    cv_.notify_all();
    for (auto& t : workers_) t.join();
  }
  int size() const { return static_cast<int>(workers_.size()) + 1; }

  // run job(thread_index) on every thread (the caller is thread 0); return when all are done
  void Run(const std::function<void(int)>& job) {
    std::lock_guard<std::mutex> run_lock(run_mu_);  // one batch at a time
    {
      std::lock_guard<std::mutex> lock(mu_);
      job_ = &job;
      pending_ = static_cast<int>(workers_.size());
      ++generation_;
    }
    cv_.notify_all();
    job(0);
    std::unique_lock<std::mutex> lock(mu_);
    done_cv_.wait(lock, [this] { return pending_ == 0; });
    job_ = nullptr;
  }

 private:
  void Loop(int index) {
    uint64_t seen = 0;
    for (;;) {
      const std::function<void(int)>* job;
      {
        std::unique_lock<std::mutex> lock(mu_);
        cv_.wait(lock, [&] { return stop_ || generation_ != seen; });
        if (stop_) return;
        seen = generation_;
        job = job_;
      }
      (*job)(index);
      {
        std::lock_guard<std::mutex> lock(mu_);
        if (--pending_ == 0) done_cv_.notify_one();
      }
    }
  }

  std::vector<std::thread> workers_;
  std::mutex mu_, run_mu_;
  std::condition_variable cv_, done_cv_;
  const std::function<void(int)>* job_ = nullptr;
  uint64_t generation_ = 0;
  int pending_ = 0;
  bool stop_ = false;
};

// ------------------------------------------------------------------ registered models
struct Stepper {
  mjModel* model = nullptr;
  std::vector<mjData*> datas;  // one per pool thread
  int nstate = 0;
  ~Stepper() {
    for (mjData* d : datas) mj_deleteData(d);
    if (model) mj_deleteModel(model);
  }
};

std::mutex g_mu;
std::unique_ptr<Pool> g_pool;
std::map<int64_t, std::shared_ptr<Stepper>> g_steppers;
int64_t g_next = 1;

std::shared_ptr<Stepper> Find(int64_t handle) {
  std::lock_guard<std::mutex> lock(g_mu);
  auto it = g_steppers.find(handle);
  return it == g_steppers.end() ? nullptr : it->second;
}

void StepOne(const mjModel* m, mjData* d, int nstate, int substeps, const float* state_in,
             const uint32_t* exact_in, const float* ctrl_in, float* state_out, uint32_t* exact_out,
             float* sensor_out, std::vector<mjtNum>& buf) {
  std::memcpy(buf.data(), exact_in, sizeof(mjtNum) * nstate);
  bool same = true;  // is the float32 view this exact state, rounded? (NaN never is)
  for (int k = 0; k < nstate && same; ++k) same = static_cast<float>(buf[k]) == state_in[k];
  if (!same)
    for (int k = 0; k < nstate; ++k) buf[k] = state_in[k];
  mj_setState(m, d, buf.data(), mjSTATE_FULLPHYSICS);
  mju_zero(d->qacc_warmstart, m->nv);
  for (int i = 0; i < mjNWARNING; ++i) d->warning[i].number = 0;
  for (int t = 0; t < substeps; ++t) {
    bool warned = false;
    for (int i = 0; i < mjNWARNING; ++i) warned = warned || d->warning[i].number > 0;
    if (warned) break;
    for (int k = 0; k < m->nu; ++k) d->ctrl[k] = ctrl_in[k];
    mj_step(m, d);
  }
  mj_getState(m, d, buf.data(), mjSTATE_FULLPHYSICS);
  std::memcpy(exact_out, buf.data(), sizeof(mjtNum) * nstate);
  for (int k = 0; k < nstate; ++k) state_out[k] = static_cast<float>(buf[k]);
  for (int k = 0; k < m->nsensordata; ++k) sensor_out[k] = static_cast<float>(d->sensordata[k]);
}

// step n envs (rows of x and u) into y (states) and z (sensors) on the pool; "" on success
std::string StepBatch(const Stepper& s, int64_t n, int substeps, const float* x, const uint32_t* e,
                      const float* u, float* y, uint32_t* f, float* z) {
  const mjModel* m = s.model;
  const int nstate = s.nstate, nu = m->nu, nsens = m->nsensordata;
  Pool* pool = g_pool.get();
  const int nthread = pool->size();
  // dynamic chunks (as mujoco.rollout: about 10 per thread), so a thread slowed by other load takes fewer
  const int64_t chunk = std::max<int64_t>(1, n / (nthread * 10));
  std::atomic<int64_t> next{0};
  pool->Run([&](int tid) {
    mjData* d = s.datas[tid];
    std::vector<mjtNum> buf(nstate);
    for (;;) {
      int64_t begin = next.fetch_add(chunk);
      if (begin >= n) return;
      int64_t end = std::min(n, begin + chunk);
      for (int64_t i = begin; i < end; ++i)
        StepOne(m, d, nstate, substeps, x + i * nstate, e + 2 * i * nstate, u + i * nu, y + i * nstate,
                f + 2 * i * nstate, z + i * nsens, buf);
    }
  });
  return "";
}

ffi::Error StepImpl(ffi::Buffer<ffi::F32> state, ffi::Buffer<ffi::U32> exact, ffi::Buffer<ffi::F32> ctrl,
                    ffi::ResultBuffer<ffi::F32> state_out, ffi::ResultBuffer<ffi::U32> exact_out,
                    ffi::ResultBuffer<ffi::F32> sensor_out,
                    int64_t handle, int64_t substeps) {
  std::shared_ptr<Stepper> s = Find(handle);
  if (!s) return ffi::Error::InvalidArgument("jaxnav native ffi: unknown model handle " + std::to_string(handle));
  const mjModel* m = s->model;
  const int nstate = s->nstate, nu = m->nu, nsens = m->nsensordata;
  const int64_t n = static_cast<int64_t>(state.element_count()) / nstate;
  if (static_cast<int64_t>(state.element_count()) != n * nstate ||
      static_cast<int64_t>(exact.element_count()) != 2 * n * nstate ||
      static_cast<int64_t>(ctrl.element_count()) != n * nu ||
      static_cast<int64_t>(state_out->element_count()) != n * nstate ||
      static_cast<int64_t>(exact_out->element_count()) != 2 * n * nstate ||
      static_cast<int64_t>(sensor_out->element_count()) != n * nsens) {
    return ffi::Error::InvalidArgument("jaxnav native ffi: state/ctrl/output sizes do not match the model (nstate " +
                                       std::to_string(nstate) + ", nu " + std::to_string(nu) + ")");
  }
  StepBatch(*s, n, static_cast<int>(substeps), state.typed_data(), exact.typed_data(), ctrl.typed_data(),
            state_out->typed_data(), exact_out->typed_data(), sensor_out->typed_data());
  return ffi::Error::Success();
}

}  // namespace

XLA_FFI_DEFINE_HANDLER_SYMBOL(JaxnavNativeStep, StepImpl,
                              ffi::Ffi::Bind()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::U32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Ret<ffi::Buffer<ffi::F32>>()
                                  .Ret<ffi::Buffer<ffi::U32>>()
                                  .Ret<ffi::Buffer<ffi::F32>>()
                                  .Attr<int64_t>("handle")
                                  .Attr<int64_t>("substeps"));

extern "C" {

// Copy the model at `model_address` (MjModel._address) into a new stepper on the process's pool
// (started on the first call with `nthread` threads); return its handle, or -1 (error in msg).
int64_t jaxnav_native_create(uintptr_t model_address, int nthread, char* msg, int msg_size) {
  const mjModel* src = reinterpret_cast<const mjModel*>(model_address);
  auto s = std::make_shared<Stepper>();
  s->model = mj_copyModel(nullptr, src);
  if (!s->model) {
    snprintf(msg, msg_size, "mj_copyModel failed");
    return -1;
  }
  s->nstate = mj_stateSize(s->model, mjSTATE_FULLPHYSICS);
  std::lock_guard<std::mutex> lock(g_mu);
  if (!g_pool) g_pool = std::make_unique<Pool>(nthread > 0 ? nthread : 1);
  for (int i = 0; i < g_pool->size(); ++i) {
    mjData* d = mj_makeData(s->model);
    if (!d) {
      snprintf(msg, msg_size, "mj_makeData failed");
      return -1;
    }
    s->datas.push_back(d);
  }
  int64_t handle = g_next++;
  g_steppers[handle] = s;
  return handle;
}

// Forget a stepper (a call still running keeps its own reference until it returns).
void jaxnav_native_free(int64_t handle) {
  std::lock_guard<std::mutex> lock(g_mu);
  g_steppers.erase(handle);
}

// The same batch step called directly (no XLA): for benchmarks that separate the physics from XLA.
int jaxnav_native_step_raw(int64_t handle, int64_t n, int substeps, const float* x, const uint32_t* e,
                           const float* u, float* y, uint32_t* f, float* z) {
  std::shared_ptr<Stepper> s = Find(handle);
  if (!s) return -1;
  StepBatch(*s, n, substeps, x, e, u, y, f, z);
  return 0;
}

int jaxnav_native_threads() {
  std::lock_guard<std::mutex> lock(g_mu);
  return g_pool ? g_pool->size() : 0;
}

}  // extern "C"
