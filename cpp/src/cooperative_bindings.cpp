// nanobind bindings of the cooperative mode's per-cycle arithmetic (sheris/cooperative.hpp),
// registered from cpp/bindings/module.cpp (bind_cooperative). Python (sheris.control.
// cooperative) validates the configuration; these check the shapes. The per-cycle arguments
// are read in place (fast_array.hpp): a call costs a few hundred nanoseconds, not microseconds.
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/tuple.h>

#include <cmath>

#include <optional>
#include <stdexcept>
#include <string>

#include "../bindings/fast_array.hpp"
#include "sheris/cooperative.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using sheris::Array;

namespace {

using In = Array<const double>;
using Out = Array<double>;

void need(const char* name, size_t size, size_t n) {
  if (size != n)
    throw std::invalid_argument(std::string(name) + ": expected " + std::to_string(n) +
                                " numbers (got " + std::to_string(size) + ")");
}

// A C-contiguous, aligned float64 numpy array of 16 numbers (a 4x4 pose) read in place, else
// nullptr (the caller then converts it).
const double* pose_in_place(PyObject* o) {
  using namespace sheris::fast_array;
  const Types& t = types();
  if (t.ndarray == nullptr || Py_TYPE(o) != t.ndarray) return nullptr;
  const auto* a = reinterpret_cast<const NumpyArrayHead*>(o);
  const int need = kCContiguous | kAligned;
  if (a->descr != t.float64 || a->nd != 2 || (a->flags & need) != need) return nullptr;
  if (a->dimensions[0] != 4 || a->dimensions[1] != 4) return nullptr;
  return reinterpret_cast<const double*>(a->data);
}

using PoseIn = nb::ndarray<const double, nb::numpy, nb::shape<4, 4>, nb::c_contig, nb::device::cpu>;

// The pose's 16 numbers: in place when possible, else through nanobind's caster (which raises
// TypeError for anything that is not a 4x4 of numbers).
template <class F>
auto with_pose(nb::handle pose, F&& f) {
  if (const double* p = pose_in_place(pose.ptr())) return f(p);
  PoseIn converted = nb::cast<PoseIn>(pose);
  return f(converted.data());
}

}  // namespace

void bind_cooperative(nb::module_& m) {
  using sheris::CooperativeCore;
  using sheris::CooperativeParams;
  nb::class_<CooperativeCore>(m, "CooperativeCore",
                              "The cooperative mode's per-cycle arithmetic (mutable: the "
                              "filters, the reference, the pivot offset, the FBG sum).")
      .def("__init__",
           [](CooperativeCore* self, const sheris::Model& model, const nb::dict& d) {
             CooperativeParams p;
             const auto num = [&d](const char* k) { return nb::cast<double>(d[k]); };
             const auto vec = [&d](const char* k) {
               const auto v = nb::cast<std::tuple<double, double, double>>(d[k]);
               return Eigen::Vector3d(std::get<0>(v), std::get<1>(v), std::get<2>(v));
             };
             p.eye_centre = vec("eye_centre");
             p.trocar = vec("trocar");
             p.force_gain = num("force_gain"), p.torque_gain = num("torque_gain");
             p.force_dead_band = num("force_dead_band"), p.torque_dead_band = num("torque_dead_band");
             p.filter_alpha = num("filter_alpha");
             p.max_tip_speed = num("max_tip_speed"), p.max_angular_speed = num("max_angular_speed");
             p.joystick_rate = num("joystick_rate");
             p.reference_leash = num("reference_leash"), p.direction_leash = num("direction_leash");
             p.rcm_push_speed = num("rcm_push_speed"), p.timestep = num("timestep");
             p.caution = num("caution"), p.sclera_gain = num("sclera_gain");
             p.max_pivot_speed = num("max_pivot_speed"), p.max_pivot_offset = num("max_pivot_offset");
             p.sclera_alpha = num("sclera_alpha"), p.estimate_period = num("estimate_period");
             new (self) CooperativeCore(model, p);
           },
           "model"_a, "params"_a, nb::keep_alive<1, 2>())
      .def("reset", &CooperativeCore::reset)
      .def("observe",
           [](CooperativeCore& c, sheris::ControlWorkspace& ws, In q, std::optional<In> fbg) {
             if (fbg) need("fbg_shifts", fbg->n, 9);
             return c.observe(ws, q.n == sheris::kJoints ? q.data() : nullptr,
                              fbg ? fbg->data() : nullptr);
           },
           "ws"_a, "q"_a, "fbg"_a.none())
      .def("fbg_mean",
           [](CooperativeCore& c, Out out) {
             need("out", out.n, 9);
             if (c.fbg_count == 0) throw std::invalid_argument("fbg_mean: no samples summed");
             c.fbg_mean(out.data());
           },
           "out"_a)
      .def("sclera",
           [](CooperativeCore& c, Array<const double, 3> force) { return c.sclera(force.data()); },
           "force_in_base"_a)
      .def("hold", [](CooperativeCore& c, nb::handle pose) {
             with_pose(pose, [&c](const double* p) { c.hold(p); return 0; });
           }, "tip_pose"_a)
      .def("target",
           [](CooperativeCore& c, nb::handle pose, Array<const double, 3> force,
              Array<const double, 3> torque, Array<const double, 2> joystick, Out out) {
             need("out", out.n, 12);
             return with_pose(pose, [&](const double* p) {
               return c.target(p, force.data(), torque.data(), joystick.data(), out.data());
             });
           },
           "tip_pose"_a, "force_in_handle"_a, "torque_in_handle"_a, "joystick"_a, "out"_a)
      .def_static("active_groups",
                  [](const sheris::ControlWorkspace& ws, Array<const double, 7> qd, double tol) {
                    return CooperativeCore::active_groups(ws, qd.data(), tol);
                  },
                  "ws"_a, "qd"_a, "tolerance"_a)
      .def_prop_rw(
          "pivot_offset", [](const CooperativeCore& c) { return Eigen::Vector3d(c.pivot_offset); },
          [](CooperativeCore& c, Array<const double, 3> v) {
            for (int i = 0; i < 3; ++i)
              if (!std::isfinite(v.data()[i]))
                throw std::invalid_argument("pivot_offset: expected 3 finite numbers (m)");
            c.pivot_offset = Eigen::Map<const Eigen::Vector3d>(v.data());
          })
      .def_prop_ro("sclera_force", [](const CooperativeCore& c) { return Eigen::Vector3d(c.sclera_force); })
      .def_prop_ro("reference", [](const CooperativeCore& c) {
        return nb::make_tuple(Eigen::Vector3d(c.reference_position),
                              Eigen::Vector3d(c.reference_direction));
      })
      .def_prop_ro("has_reference", [](const CooperativeCore& c) { return c.has_reference; })
      .def_prop_ro("q_valid", [](const CooperativeCore& c) { return c.q_valid; })
      .def_prop_ro("lateral", [](const CooperativeCore& c) { return c.lateral; })
      .def_prop_ro("fbg_count", [](const CooperativeCore& c) { return c.fbg_count; });
}
