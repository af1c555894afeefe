// DAQP called from C++ on the controller's workspace, with the daqp wheel's own compiled solver.
//
// daqp's Python interface (Cython) costs far more than its solve on this small QP: an update
// and a solve take ~40 µs of glue around DAQP's ~3 µs (measured on the project's VM). The
// wheel's extension exports DAQP's C API (setup_daqp_main, daqp_update_ldp, daqp_solve, ...);
// this finds those functions in the loaded module (dlsym) and makes exactly the calls the
// Cython glue makes for sheris.control.qp.DaqpQP, on the core workspace's buffers: the same
// machine code on the same data, so the same iterations and solutions bit for bit. The struct
// layouts are DAQP 0.11.0's (third_party/daqp/types.h, MIT); sheris.control.qp uses this only
// when that version is installed.
#pragma once

#include <dlfcn.h>

#include <cstdlib>
#include <stdexcept>
#include <string>

#include "../third_party/daqp/types.h"

namespace sheris {
namespace daqp_direct {

// DAQP's api.h (0.11.0)
struct DAQPResult {
  c_float* x;
  c_float* lam;
  c_float fval;
  c_float soft_slack;
  int exitflag;
  int iter;
  int nodes;
  c_float solve_time;
  c_float setup_time;
};
// DAQP's constants.h: DAQP_UPDATE_Rinv | _M | _v | _d | _sense (what DaqpQP's update sets)
constexpr int kUpdateAll = 1 | 2 | 4 | 8 | 16;

struct Api {
  void (*allocate_settings)(DAQPWorkspace*);
  int (*setup)(DAQPProblem*, DAQPWorkspace*, c_float*, int);
  int (*update)(const int, DAQPWorkspace*, DAQPProblem*);
  void (*solve)(DAQPResult*, DAQPWorkspace*);
  void (*free_workspace)(DAQPWorkspace*);
  void (*free_ldp)(DAQPWorkspace*);
};

inline Api load(const std::string& library) {
  // the module is loaded already (import daqp): only its handle is wanted
  void* h = dlopen(library.c_str(), RTLD_NOW | RTLD_NOLOAD);
  if (h == nullptr) throw std::invalid_argument("library: not loaded (" + library + ")");
  auto sym = [&](const char* name) {
    void* p = dlsym(h, name);
    if (p == nullptr) throw std::invalid_argument(std::string("library: no symbol ") + name);
    return p;
  };
  Api a;
  a.allocate_settings = reinterpret_cast<decltype(a.allocate_settings)>(sym("allocate_daqp_settings"));
  a.setup = reinterpret_cast<decltype(a.setup)>(sym("setup_daqp_main"));
  a.update = reinterpret_cast<decltype(a.update)>(sym("daqp_update_ldp"));
  a.solve = reinterpret_cast<decltype(a.solve)>(sym("daqp_solve"));
  a.free_workspace = reinterpret_cast<decltype(a.free_workspace)>(sym("free_daqp_workspace"));
  a.free_ldp = reinterpret_cast<decltype(a.free_ldp)>(sym("free_daqp_ldp"));
  return a;
}

// One DAQP workspace on n variables, ms = n simple bounds and m - ms rows, reading the given
// buffers in place (H n x n, f n, A (m - ms) x n row-major, bupper and blower m).
template <int N, int M>
struct Solver {
  Api api;
  DAQPWorkspace* work = nullptr;
  DAQPProblem qp{};
  int cold[M] = {};  // the sense of a cold start (Model.setup's, reused as DaqpQP does)
  double x[N] = {}, lam[M] = {};

  // cold_sense: M entries, the sense of a cold start (DaqpQP's; DAQP's flags, e.g. 3 =
  // ACTIVE | LOWER: a simple bound active at its lower end)
  Solver(const std::string& library, double* H, double* f, double* A, double* bupper,
         double* blower, double primal_tol, int iter_limit, double time_limit,
         const int* cold_sense)
      : api(load(library)) {
    for (int i = 0; i < M; ++i) cold[i] = cold_sense[i];
    work = static_cast<DAQPWorkspace*>(std::calloc(1, sizeof(DAQPWorkspace)));
    if (work == nullptr) throw std::bad_alloc();
    api.allocate_settings(work);  // defaults, then DaqpQP's three settings
    work->settings->primal_tol = primal_tol;
    work->settings->iter_limit = iter_limit;
    work->settings->time_limit = time_limit;
    qp = DAQPProblem{N, M, N, H, f, A, bupper, blower, cold, nullptr, 0, 0};
    c_float setup_time = 0.0;
    const DAQPSettings settings = *work->settings;  // Model.setup restores them after
    const int flag = api.setup(&qp, work, &setup_time, 0);
    if (flag >= 0) *work->settings = settings;
    if (flag < 0) {
      std::free(work);
      work = nullptr;
      throw std::runtime_error("DAQP setup failed");
    }
  }
  Solver(const Solver&) = delete;
  Solver& operator=(const Solver&) = delete;
  ~Solver() {
    if (work != nullptr) {
      api.free_workspace(work);
      api.free_ldp(work);
      std::free(work);
    }
  }
  // Model.update (all data, the previous active set when warm, else the cold sense) and
  // Model.solve: (exitflag, iterations), the solution in x.
  std::pair<int, int> solve(bool warm) {
    qp.sense = warm ? work->sense : cold;
    api.update(kUpdateAll, work, &qp);
    DAQPResult res{x, lam, 0, 0, 0, 0, 0, 0, 0};
    api.solve(&res, work);
    return {res.exitflag, res.iter};
  }
};

}  // namespace daqp_direct
}  // namespace sheris
