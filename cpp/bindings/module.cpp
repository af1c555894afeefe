// nanobind bindings of the sheris C++ core (module sheris._core).
//
// Inputs are validated in Python (sheris.kinematics); these functions assume finite inputs of
// the right shape and check only the shapes. Batched calls release the GIL.
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <cmath>
#include <cstring>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>

#include "daqp_direct.hpp"
#include "fast_array.hpp"
#include "sheris/control.hpp"
#include "sheris/fbg.hpp"
#include "sheris/ik.hpp"
#include "sheris/kinematics.hpp"
#include "sheris/sim.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using namespace sheris;

namespace {

using Matrix4dRow = Eigen::Matrix<double, 4, 4, Eigen::RowMajor>;
template <int Cols>
using BatchIn = nb::ndarray<const double, nb::numpy, nb::shape<-1, Cols>, nb::c_contig, nb::device::cpu>;

Matrix4dRow to_matrix(const Eigen::Isometry3d& T) { return T.matrix(); }

template <class T>
nb::ndarray<nb::numpy, T> owned_array(T* data, std::initializer_list<size_t> shape) {
  nb::capsule owner(data, [](void* p) noexcept { delete[] static_cast<T*>(p); });
  return nb::ndarray<nb::numpy, T>(data, shape, owner);
}

void bind_model(nb::module_& m) {
  nb::class_<Model>(m, "Model", "Immutable kinematic model of SHER + I²RIS in the eye (SI units).")
      .def("__init__",
           [](Model* self, const std::vector<Eigen::Matrix4d>& origins,
              const std::vector<Eigen::Vector3d>& axes, const std::vector<int>& prismatic,
              const Eigen::Matrix4d& mount, double shaft_length, int snake_joints,
              double rolling_radius, double link_length, double tip_length,
              const Vector7d& lower, const Vector7d& upper, const Vector7d& velocity,
              const Eigen::Vector3d& trocar, const Eigen::Vector3d& eye_centre,
              double eye_radius) {
             if (origins.size() != kSherJoints || axes.size() != kSherJoints ||
                 prismatic.size() != kSherJoints)
               throw std::invalid_argument("SHER has exactly 5 joints");
             Model model;
             for (int i = 0; i < kSherJoints; ++i) {
               model.origin[i].matrix() = origins[i];
               model.axis[i] = axes[i];
               model.type[i] = prismatic[i] ? JointType::Prismatic : JointType::Revolute;
             }
             model.mount.matrix() = mount;
             model.shaft_length = shaft_length;
             model.snake_joints = snake_joints;
             model.rolling_radius = rolling_radius;
             model.link_length = link_length;
             model.tip_length = tip_length;
             model.lower = lower;
             model.upper = upper;
             model.velocity = velocity;
             model.trocar = trocar;
             model.eye_centre = eye_centre;
             model.eye_radius = eye_radius;
             model.finalize();
             new (self) Model(model);
           },
           "origins"_a, "axes"_a, "prismatic"_a, "mount"_a, "shaft_length"_a, "snake_joints"_a,
           "rolling_radius"_a, "link_length"_a, "tip_length"_a, "lower"_a, "upper"_a,
           "velocity"_a, "trocar"_a, "eye_centre"_a, "eye_radius"_a)
      .def_prop_ro("frame_count", &Model::frame_count)
      .def_prop_ro("nbytes", [](const Model&) { return sizeof(Model); },
                   "Memory of the model (bytes): a fixed-size struct, no tables, no heap.")
      .def_prop_ro("virtual_joints", &Model::virtual_joints)
      .def_prop_ro("trocar", [](const Model& m) { return m.trocar; })
      .def_prop_ro("eye_centre", [](const Model& m) { return m.eye_centre; })
      .def_prop_ro("lower", [](const Model& m) { return m.lower; })
      .def_prop_ro("upper", [](const Model& m) { return m.upper; })
      .def_prop_ro("velocity", [](const Model& m) { return m.velocity; });
}

void bind_kinematics(nb::module_& m) {
  m.def("forward", [](const Model& model, const Vector7d& q) { return to_matrix(forward(model, q)); },
        "model"_a, "q"_a, "Tip pose (4x4) in the base frame.");

  m.def("forward_batch",
        [](const Model& model, BatchIn<7> q) {
          const size_t n = q.shape(0);
          double* out = new double[n * 16];
          {
            nb::gil_scoped_release release;
            for (size_t k = 0; k < n; ++k) {
              const Vector7d qk = Eigen::Map<const Vector7d>(q.data() + 7 * k);
              Eigen::Map<Matrix4dRow>(out + 16 * k) = forward(model, qk).matrix();
            }
          }
          return owned_array(out, {n, 4, 4});
        },
        "model"_a, "q"_a, "Tip poses (N x 4 x 4) for N configurations (N x 7).");

  m.def("forward_frames",
        [](const Model& model, const Vector7d& q) {
          std::vector<Eigen::Isometry3d> frames;
          forward_frames(model, q, frames);
          const size_t n = frames.size();
          double* out = new double[n * 16];
          for (size_t k = 0; k < n; ++k) Eigen::Map<Matrix4dRow>(out + 16 * k) = frames[k].matrix();
          return owned_array(out, {n, 4, 4});
        },
        "model"_a, "q"_a, "Every frame of the chain (F x 4 x 4), see Model.frame_count.");

  m.def("forward_frames_batch",
        [](const Model& model, BatchIn<7> q) {
          const size_t n = q.shape(0), f = static_cast<size_t>(model.frame_count());
          double* out = new double[n * f * 16];
          {
            nb::gil_scoped_release release;
            std::vector<Eigen::Isometry3d> frames;
            for (size_t k = 0; k < n; ++k) {
              forward_frames(model, Eigen::Map<const Vector7d>(q.data() + 7 * k), frames);
              for (size_t j = 0; j < f; ++j)
                Eigen::Map<Matrix4dRow>(out + 16 * (k * f + j)) = frames[j].matrix();
            }
          }
          return owned_array(out, {n, f, 4, 4});
        },
        "model"_a, "q"_a, "Every frame for N configurations (N x F x 4 x 4).");

  m.def("jacobian", [](const Model& model, const Vector7d& q) { return jacobian(model, q); },
        "model"_a, "q"_a, "Tip geometric Jacobian (6x7, base frame, [v; w]).");

  m.def("jacobian_batch",
        [](const Model& model, BatchIn<7> q) {
          const size_t n = q.shape(0);
          double* out = new double[n * 42];
          {
            nb::gil_scoped_release release;
            for (size_t k = 0; k < n; ++k) {
              const Vector7d qk = Eigen::Map<const Vector7d>(q.data() + 7 * k);
              Eigen::Map<Eigen::Matrix<double, 6, 7, Eigen::RowMajor>>(out + 42 * k) = jacobian(model, qk);
            }
          }
          return owned_array(out, {n, 6, 7});
        },
        "model"_a, "q"_a, "Tip Jacobians (N x 6 x 7).");

  m.def("to_eye",
        [](const Model& model, const Vector7d& q) {
          double err = 0;
          Vector5d e = to_eye(model, q, &err);
          return nb::make_tuple(e, err);
        },
        "model"_a, "q"_a, "(q_eye (5,), rcm_error (m)).");

  m.def("to_eye_batch",
        [](const Model& model, BatchIn<7> q) {
          const size_t n = q.shape(0);
          double* eye = new double[n * 5];
          double* err = new double[n];
          {
            nb::gil_scoped_release release;
            for (size_t k = 0; k < n; ++k)
              Eigen::Map<Vector5d>(eye + 5 * k) =
                  to_eye(model, Eigen::Map<const Vector7d>(q.data() + 7 * k), err + k);
          }
          return nb::make_tuple(owned_array(eye, {n, 5}), owned_array(err, {n}));
        },
        "model"_a, "q"_a, "(q_eye (N x 5), rcm_error (N,)).");

  m.def("from_eye", [](const Model& model, const Vector5d& e) { return from_eye(model, e); },
        "model"_a, "q_eye"_a, "Robot joints (7,) for eye coordinates (5,).");

  m.def("from_eye_batch",
        [](const Model& model, BatchIn<5> e) {
          const size_t n = e.shape(0);
          double* out = new double[n * 7];
          {
            nb::gil_scoped_release release;
            for (size_t k = 0; k < n; ++k)
              Eigen::Map<Vector7d>(out + 7 * k) =
                  from_eye(model, Eigen::Map<const Vector5d>(e.data() + 5 * k));
          }
          return owned_array(out, {n, 7});
        },
        "model"_a, "q_eye"_a, "Robot joints (N x 7) for eye coordinates (N x 5).");

  m.def("from_eye_jacobian",
        [](const Model& model, const Vector5d& e) { return from_eye_jacobian(model, e); },
        "model"_a, "q_eye"_a, "d q / d q_eye (7x5).");

  m.def("eye_jacobian", [](const Model& model, const Vector7d& q) { return eye_jacobian(model, q); },
        "model"_a, "q"_a, "d q_eye / d q (5x7).");

  m.def("rcm_error_vector",
        [](const Model& model, const Vector7d& q) {
          Matrix3x7d J;
          Eigen::Vector3d e = rcm_error_vector(model, q, &J);
          return nb::make_tuple(e, J);
        },
        "model"_a, "q"_a, "(RCM error vector (3,) in m, its Jacobian (3x7)).");
}

// ---- inverse kinematics ------------------------------------------------------------------------
// The Python layer validates; these re-check the targets cheaply (finite, non-zero direction)
// and raise ValueError naming the field, so the fast path needs no numpy checks.

IKOptions ik_options(double tol_position, double tol_direction, int max_iterations, int restarts,
                     double length_scale) {
  if (!(tol_position > 0) || !(tol_direction > 0) || !(length_scale > 0) || max_iterations < 1 ||
      restarts < 0 || !std::isfinite(tol_position) || !std::isfinite(tol_direction) ||
      !std::isfinite(length_scale))
    throw std::invalid_argument("options");
  IKOptions o;
  o.tol_position = tol_position;
  o.tol_direction = tol_direction;
  o.max_iterations = max_iterations;
  o.restarts = restarts;
  o.length_scale = length_scale;
  return o;
}

bool finite(const double* v, int n) {
  for (int i = 0; i < n; ++i)
    if (!std::isfinite(v[i])) return false;
  return true;
}

// A finite position and a finite, non-zero direction; "" when fine, else the bad field.
const char* bad_target(const double* position, const double* direction) {
  if (!finite(position, 3)) return "position";
  if (direction) {
    if (!finite(direction, 3)) return "direction";
    const double n2 = direction[0] * direction[0] + direction[1] * direction[1] + direction[2] * direction[2];
    if (!(n2 > 1e-24) || !std::isfinite(n2)) return "direction";
  }
  return "";
}

// Read-only arrays q (7) and q_eye (5) sharing one allocation: the cheapest numpy output.
nb::tuple result_tuple(const IKResult& r) {
  double* data = new double[12];
  Eigen::Map<Vector7d>{data} = r.q;
  Eigen::Map<Vector5d>{data + 7} = r.q_eye;
  nb::capsule owner(data, [](void* p) noexcept { delete[] static_cast<double*>(p); });
  using Out = nb::ndarray<nb::numpy, const double, nb::ndim<1>>;
  return nb::make_tuple(Out(data, {7}, owner), Out(data + 7, {5}, owner),
                        static_cast<int>(r.status), r.iterations, r.position_error,
                        r.direction_error);
}

// Small fixed-size inputs: numpy arrays read in place (fast_array.hpp), much cheaper to accept
// than Eigen's or nanobind's ndarray caster.
template <int N>
using VecIn = Array<const double, N>;

PositionObjective objective_of(const Vector5d& weights, const Vector5d& reference,
                               const Eigen::Vector3d& preferred_direction, double direction_weight) {
  PositionObjective obj;
  if (!finite(weights.data(), 5) || (weights.array() < 0).any()) throw std::invalid_argument("weights");
  if (!finite(reference.data(), 5)) throw std::invalid_argument("reference");
  if (!(direction_weight >= 0) || !std::isfinite(direction_weight))
    throw std::invalid_argument("direction_weight");
  const double n = preferred_direction.norm();
  if (!(n > 1e-12) || !std::isfinite(n)) throw std::invalid_argument("preferred_direction");
  obj.weights = weights;
  obj.reference = reference;
  obj.preferred_direction = preferred_direction / n;
  obj.direction_weight = direction_weight;
  return obj;
}

struct BatchOut {
  size_t n;
  double *q, *q_eye, *position_error, *direction_error;
  int32_t *status, *iterations;
  explicit BatchOut(size_t n_)
      : n(n_), q(new double[n_ * 7]), q_eye(new double[n_ * 5]), position_error(new double[n_]),
        direction_error(new double[n_]), status(new int32_t[n_]), iterations(new int32_t[n_]) {}
  void store(size_t k, const IKResult& r) {
    Eigen::Map<Vector7d>(q + 7 * k) = r.q;
    Eigen::Map<Vector5d>(q_eye + 5 * k) = r.q_eye;
    position_error[k] = r.position_error;
    direction_error[k] = r.direction_error;
    status[k] = static_cast<int32_t>(r.status);
    iterations[k] = r.iterations;
  }
  nb::tuple release() {
    return nb::make_tuple(owned_array(q, {n, 7}), owned_array(q_eye, {n, 5}),
                          owned_array(status, {n}), owned_array(iterations, {n}),
                          owned_array(position_error, {n}), owned_array(direction_error, {n}));
  }
};

void check_batch(size_t n, const std::optional<BatchIn<7>>& seeds) {
  if (seeds && seeds->shape(0) != n) throw std::invalid_argument("seeds");
}

void bind_ik(nb::module_& m) {
  m.def("solve_ik",
        [](const Model& model, VecIn<3> position, VecIn<3> direction, std::optional<VecIn<7>> seed,
           double tol_position, double tol_direction, int max_iterations, int restarts,
           double length_scale) {
          const char* bad = bad_target(position.data(), direction.data());
          if (*bad) throw std::invalid_argument(bad);
          if (seed && !finite(seed->data(), 7)) throw std::invalid_argument("seed");
          const IKOptions o = ik_options(tol_position, tol_direction, max_iterations, restarts, length_scale);
          Vector7d q0;
          if (seed) q0 = Eigen::Map<const Vector7d>(seed->data());
          return result_tuple(solve_ik(model, Eigen::Map<const Eigen::Vector3d>(position.data()),
                                       Eigen::Map<const Eigen::Vector3d>(direction.data()),
                                       seed ? &q0 : nullptr, o));
        },
        "model"_a, "position"_a, "direction"_a, "seed"_a.none(), "tol_position"_a,
        "tol_direction"_a, "max_iterations"_a, "restarts"_a, "length_scale"_a,
        "5-DoF IK, target in the eye frame: (q, q_eye, status, iterations, position_error, "
        "direction_error).");

  m.def("solve_ik_position",
        [](const Model& model, VecIn<3> position, std::optional<VecIn<7>> seed,
           const Vector5d& weights, const Vector5d& reference, const Eigen::Vector3d& preferred_direction,
           double direction_weight, double tol_position, int max_iterations, int restarts,
           double length_scale) {
          if (*bad_target(position.data(), nullptr)) throw std::invalid_argument("position");
          if (seed && !finite(seed->data(), 7)) throw std::invalid_argument("seed");
          const PositionObjective obj = objective_of(weights, reference, preferred_direction, direction_weight);
          const IKOptions o = ik_options(tol_position, 1.0, max_iterations, restarts, length_scale);
          Vector7d q0;
          if (seed) q0 = Eigen::Map<const Vector7d>(seed->data());
          return result_tuple(solve_ik_position(model, Eigen::Map<const Eigen::Vector3d>(position.data()),
                                                seed ? &q0 : nullptr, obj, o));
        },
        "model"_a, "position"_a, "seed"_a.none(), "weights"_a, "reference"_a,
        "preferred_direction"_a, "direction_weight"_a, "tol_position"_a, "max_iterations"_a,
        "restarts"_a, "length_scale"_a, "Position-only IK with a secondary objective.");

  m.def("solve_ik_batch",
        [](const Model& model, BatchIn<3> positions, BatchIn<3> directions,
           std::optional<BatchIn<7>> seeds, double tol_position, double tol_direction,
           int max_iterations, int restarts, double length_scale) {
          const size_t n = positions.shape(0);
          if (directions.shape(0) != n) throw std::invalid_argument("directions");
          check_batch(n, seeds);
          const IKOptions o = ik_options(tol_position, tol_direction, max_iterations, restarts, length_scale);
          for (size_t k = 0; k < n; ++k) {
            const char* bad = bad_target(positions.data() + 3 * k, directions.data() + 3 * k);
            if (*bad) throw std::invalid_argument(std::string(bad) + "s[" + std::to_string(k) + "]");
          }
          BatchOut out(n);
          {
            nb::gil_scoped_release release;
            for (size_t k = 0; k < n; ++k) {
              Vector7d seed;
              if (seeds) seed = Eigen::Map<const Vector7d>(seeds->data() + 7 * k);
              out.store(k, solve_ik(model, Eigen::Map<const Eigen::Vector3d>(positions.data() + 3 * k),
                                    Eigen::Map<const Eigen::Vector3d>(directions.data() + 3 * k),
                                    seeds ? &seed : nullptr, o));
            }
          }
          return out.release();
        },
        "model"_a, "positions"_a, "directions"_a, "seeds"_a.none(), "tol_position"_a,
        "tol_direction"_a, "max_iterations"_a, "restarts"_a, "length_scale"_a,
        "5-DoF IK for N targets: (q (N,7), q_eye (N,5), status (N,), iterations (N,), "
        "position_error (N,), direction_error (N,)).");

  m.def("solve_ik_position_batch",
        [](const Model& model, BatchIn<3> positions, std::optional<BatchIn<7>> seeds,
           const Vector5d& weights, const Vector5d& reference, const Eigen::Vector3d& preferred_direction,
           double direction_weight, double tol_position, int max_iterations, int restarts,
           double length_scale) {
          const size_t n = positions.shape(0);
          check_batch(n, seeds);
          const PositionObjective obj = objective_of(weights, reference, preferred_direction, direction_weight);
          const IKOptions o = ik_options(tol_position, 1.0, max_iterations, restarts, length_scale);
          for (size_t k = 0; k < n; ++k)
            if (*bad_target(positions.data() + 3 * k, nullptr))
              throw std::invalid_argument("positions[" + std::to_string(k) + "]");
          BatchOut out(n);
          {
            nb::gil_scoped_release release;
            for (size_t k = 0; k < n; ++k) {
              Vector7d seed;
              if (seeds) seed = Eigen::Map<const Vector7d>(seeds->data() + 7 * k);
              out.store(k, solve_ik_position(model, Eigen::Map<const Eigen::Vector3d>(positions.data() + 3 * k),
                                             seeds ? &seed : nullptr, obj, o));
            }
          }
          return out.release();
        },
        "model"_a, "positions"_a, "seeds"_a.none(), "weights"_a, "reference"_a,
        "preferred_direction"_a, "direction_weight"_a, "tol_position"_a, "max_iterations"_a,
        "restarts"_a, "length_scale"_a, "Position-only IK for N targets (same tuple as solve_ik_batch).");

  m.def("ik_initial_guess",
        [](const Model& model, const Eigen::Vector3d& position, const Eigen::Vector3d& direction) {
          const char* bad = bad_target(position.data(), direction.data());
          if (*bad) throw std::invalid_argument(bad);
          return ik_initial_guess(model, position, direction);
        },
        "model"_a, "position"_a, "direction"_a, "Analytic initial guess (eye coordinates, 5).");

  m.def("dist_interval",
        [](const Model& model, double roll, double tilt) {
          double lo = 0, hi = 0;
          const bool ok = dist_interval(model, roll, tilt, &lo, &hi);
          return nb::make_tuple(ok, lo, hi);
        },
        "model"_a, "roll"_a, "tilt"_a, "(feasible, lo, hi): the feasible dist interval (m).");
}


// ---- the controller's QP data ------------------------------------------------------------------
// One call per control cycle builds the QP in the workspace; Python keeps read-only views of its
// arrays (made once), hands them to the solver (DAQP reads writable views of the same memory in
// place: solver_buffers) and gives the solution back for the command check.

ControlParams control_params(const nb::dict& d) {
  ControlParams p;
  struct Number { const char* name; double ControlParams::*field; };
  static const Number numbers[] = {
      {"eye_radius", &ControlParams::eye_radius}, {"retina_margin", &ControlParams::retina_margin},
      {"pipe_radius", &ControlParams::pipe_radius}, {"shaft_radius", &ControlParams::shaft_radius},
      {"snake_radius", &ControlParams::snake_radius}, {"timestep", &ControlParams::timestep},
      {"position_gain", &ControlParams::position_gain},
      {"direction_gain", &ControlParams::direction_gain},
      {"max_tip_speed", &ControlParams::max_tip_speed},
      {"max_tip_angular_speed", &ControlParams::max_tip_angular_speed},
      {"direction_length", &ControlParams::direction_length}, {"damping", &ControlParams::damping},
      {"posture_weight", &ControlParams::posture_weight},
      {"posture_gain", &ControlParams::posture_gain}, {"rcm_weight", &ControlParams::rcm_weight},
      {"rcm_gain", &ControlParams::rcm_gain}, {"rcm_tolerance", &ControlParams::rcm_tolerance},
      {"rcm_eta", &ControlParams::rcm_eta}, {"retina_eta", &ControlParams::retina_eta},
      {"lens_eta", &ControlParams::lens_eta}, {"light_pipe_eta", &ControlParams::light_pipe_eta},
      {"lens_clearance", &ControlParams::lens_clearance},
      {"light_pipe_clearance", &ControlParams::light_pipe_clearance},
      {"joint_margin", &ControlParams::joint_margin}, {"joint_eta", &ControlParams::joint_eta},
      {"speed_fraction", &ControlParams::speed_fraction},
      {"slack_weight", &ControlParams::slack_weight},
      {"keepout_tightening", &ControlParams::keepout_tightening},
      {"reference_speed", &ControlParams::reference_speed},
      {"relaxed_slack", &ControlParams::relaxed_slack}};
  struct Vector { const char* name; Eigen::Vector3d ControlParams::*field; };
  static const Vector vectors[] = {{"eye_centre", &ControlParams::eye_centre},
                                   {"lens_centre", &ControlParams::lens_centre},
                                   {"lens_semi_axes", &ControlParams::lens_semi_axes},
                                   {"pipe_trocar", &ControlParams::pipe_trocar},
                                   {"pipe_tip", &ControlParams::pipe_tip}};
  size_t used = 0;
  auto require = [&](const char* name) {
    if (!d.contains(name)) throw std::invalid_argument(std::string("control parameters: missing ") + name);
    ++used;
    return d[name];
  };
  for (const Number& n : numbers) p.*(n.field) = nb::cast<double>(require(n.name));
  for (const Vector& v : vectors) p.*(v.field) = nb::cast<Eigen::Vector3d>(require(v.name));
  p.position_task = nb::cast<bool>(require("position_task"));
  if (used != d.size()) throw std::invalid_argument("control parameters: unknown keys");
  return p;
}

nb::ndarray<nb::numpy, const double> view_of(const double* data, size_t size) {
  return nb::ndarray<nb::numpy, const double>(data, {size});
}

template <class Matrix>
nb::ndarray<nb::numpy, const double> view_of(const Matrix& a) {
  if (a.cols() == 1) return nb::ndarray<nb::numpy, const double>(a.data(), {size_t(a.rows())});
  return nb::ndarray<nb::numpy, const double>(a.data(), {size_t(a.rows()), size_t(a.cols())});
}

nb::tuple clearance_tuple(const Clearances& c) {
  return nb::make_tuple(c.rcm_error, c.retina, c.lens, c.light_pipe);
}

using QIn = Array<const double>;

// The controller's target from its four arrays (m, unit direction, m/s, rad/s; eye frame).
ControlTarget control_target(const VecIn<3>& position, const std::optional<VecIn<3>>& direction,
                             const VecIn<3>& velocity, const VecIn<3>& angular_velocity) {
  ControlTarget t;
  t.position_in_eye = Eigen::Map<const Eigen::Vector3d>(position.data());
  t.velocity_in_eye = Eigen::Map<const Eigen::Vector3d>(velocity.data());
  t.angular_velocity_in_eye = Eigen::Map<const Eigen::Vector3d>(angular_velocity.data());
  t.has_direction = direction.has_value();
  if (direction) t.direction_in_eye = Eigen::Map<const Eigen::Vector3d>(direction->data());
  return t;
}

void check_workspace(const ControlModel& model, const ControlWorkspace& ws) {
  if (ws.model != &model) throw std::invalid_argument("workspace: made for another ControlModel");
}

void bind_control(nb::module_& m) {
  nb::class_<ControlModel>(m, "ControlModel",
                           "Immutable data of the controller's QP: the kinematic model, the eye's "
                           "keep-outs, the configuration (SI units).")
      .def("__init__",
           [](ControlModel* self, const Model& model, const nb::dict& params) {
             new (self) ControlModel(model, control_params(params));
           },
           "model"_a, "params"_a)
      .def_prop_ro("snake_points", [](const ControlModel& c) { return c.snake_points; })
      .def_prop_ro("speed", [](const ControlModel& c) { return c.speed; })
      .def_prop_ro("lower_soft", [](const ControlModel& c) { return c.lower_soft; })
      .def_prop_ro("upper_soft", [](const ControlModel& c) { return c.upper_soft; });

  nb::class_<ControlWorkspace>(m, "ControlWorkspace",
                               "Mutable per-controller QP data: H, g, C, u, lower, upper (views, "
                               "rewritten by control_qp), the rows A, b in joint speeds.")
      .def(nb::init<const ControlModel&>(), "model"_a, nb::keep_alive<1, 2>())
      .def_prop_ro("H", [](const ControlWorkspace& w) { return view_of(w.H); }, nb::rv_policy::reference_internal)
      .def_prop_ro("g", [](const ControlWorkspace& w) { return view_of(w.g); }, nb::rv_policy::reference_internal)
      .def_prop_ro("C", [](const ControlWorkspace& w) { return view_of(w.C); }, nb::rv_policy::reference_internal)
      .def_prop_ro("u", [](const ControlWorkspace& w) { return view_of(w.bounds_upper.data() + kQPVars, kRows); }, nb::rv_policy::reference_internal)
      .def_prop_ro("lower", [](const ControlWorkspace& w) { return view_of(w.bounds_lower.data(), kQPVars); }, nb::rv_policy::reference_internal)
      .def_prop_ro("upper", [](const ControlWorkspace& w) { return view_of(w.bounds_upper.data(), kQPVars); }, nb::rv_policy::reference_internal)
      .def_prop_ro("solver_buffers",
                   [](nb::handle self) {
                     // DAQP's interface takes writable buffers only; it reads them in place
                     ControlWorkspace& w = nb::cast<ControlWorkspace&>(self);
                     using Out = nb::ndarray<nb::numpy, double>;
                     constexpr size_t n = kQPVars, m = kRows, b = kQPVars + kRows;
                     return nb::make_tuple(Out(w.H.data(), {n, n}, self), Out(w.g.data(), {n}, self),
                                           Out(w.C.data(), {m, n}, self),
                                           Out(w.bounds_upper.data(), {b}, self),
                                           Out(w.bounds_lower.data(), {b}, self));
                   },
                   "(H, g, C, bounds_upper, bounds_lower): writable views in DAQP's layout (the "
                   "bounds on x, then the rows' bounds), for the solver to read in place; "
                   "rewritten by control_qp, never to be written from Python.")
      .def_prop_rw(
          "rcm_offset",
          [](const ControlWorkspace& w) { return Eigen::Vector3d(w.rcm_offset); },
          [](ControlWorkspace& w, VecIn<3> offset) {
            const Eigen::Vector3d v = Eigen::Map<const Eigen::Vector3d>(offset.data());
            if (!v.allFinite()) throw std::invalid_argument("rcm_offset: expected 3 finite numbers (m)");
            w.rcm_offset = v;
          },
          "The pivot's offset from the trocar (m, base frame) that the RCM rows and drive-back "
          "hold the shaft to (zero by default).")
      .def_prop_ro("A", [](const ControlWorkspace& w) { return view_of(w.A); }, nb::rv_policy::reference_internal)
      .def_prop_ro("b", [](const ControlWorkspace& w) { return view_of(w.b); }, nb::rv_policy::reference_internal);

  m.def("control_qp",
        [](const ControlModel& model, ControlWorkspace& ws, QIn q, VecIn<3> position,
           std::optional<VecIn<3>> direction, VecIn<3> velocity, VecIn<3> angular_velocity) {
          check_workspace(model, ws);
          QPStatus status = QPStatus::QNotFinite;
          if (q.shape(0) == kJoints) {
            const ControlTarget t = control_target(position, direction, velocity, angular_velocity);
            status = control_qp(model, Eigen::Map<const Vector7d>(q.data()), t, ws);
          }
          const Clearances& c = ws.clearances;
          return nb::make_tuple(static_cast<int>(status), c.rcm_error, c.retina, c.lens,
                                c.light_pipe, ws.position_error, ws.direction_error);
        },
        "model"_a, "workspace"_a, "q"_a, "position"_a, "direction"_a.none(), "velocity"_a,
        "angular_velocity"_a,
        "Builds the cycle's QP in the workspace: (status, rcm_error, retina, lens, light_pipe, "
        "position_error, direction_error); status 0 ok, 1 q not 7 finite numbers, 2 target not "
        "finite, 3 QP data not finite.");

  m.def("control_command",
        [](const ControlModel& model, QIn q, QIn x) {
          if (q.shape(0) != kJoints) throw std::invalid_argument("q");
          const Eigen::Map<const Vector7d> qv(q.data());
          const Command c = control_command(model, qv, x.data(), static_cast<int>(x.shape(0)));
          // bit j: joint j's command at its box (within 1e-6 of its speed): what the box allows,
          // not what the tracking asked for
          int saturated = 0;
          if (c.status == CommandStatus::Ok || c.status == CommandStatus::Relaxed) {
            Vector7d lo, hi;
            velocity_bounds(model, qv, lo, hi);
            for (int j = 0; j < kJoints; ++j) {
              const double tol = 1e-6 * model.speed[j];
              if (c.qd[j] >= hi[j] - tol || c.qd[j] <= lo[j] + tol) saturated |= 1 << j;
            }
          }
          double* data = new double[kJoints + kGroups];  // qd and slack, one allocation
          Eigen::Map<Vector7d>{data} = c.qd;
          Eigen::Map<Eigen::Vector4d>{data + kJoints} = c.slack;
          nb::capsule owner(data, [](void* p) noexcept { delete[] static_cast<double*>(p); });
          using Out = nb::ndarray<nb::numpy, double, nb::ndim<1>>;
          return nb::make_tuple(static_cast<int>(c.status), Out(data, {kJoints}, owner),
                                Out(data + kJoints, {kGroups}, owner), c.relaxed_mask, c.joint,
                                saturated);
        },
        "model"_a, "q"_a, "x"_a,
        "The command from a QP solution x: (status, qd (7,), slack (4,) m/s, relaxed_mask, "
        "joint, saturated_mask); status 0 ok, 1 relaxed, 2 x not finite, 3 speed fault, 4 "
        "position fault (qd then the offending command, never to be sent); saturated_mask bit j "
        "when joint j's command is at its box.");

  m.def("control_command_into",
        [](const ControlModel& model, QIn q, QIn x, Array<double, kJoints> qd,
           Array<double, kGroups> slack) {
          if (q.shape(0) != kJoints) throw std::invalid_argument("q");
          const Eigen::Map<const Vector7d> qv(q.data());
          const Command c = control_command(model, qv, x.data(), static_cast<int>(x.shape(0)));
          const bool command = c.status == CommandStatus::Ok || c.status == CommandStatus::Relaxed;
          const int saturated = command ? saturated_mask(model, qv, c.qd) : 0;
          Eigen::Map<Vector7d>{qd.data()} = c.qd;
          Eigen::Map<Eigen::Vector4d>{slack.data()} = c.slack;
          return nb::make_tuple(static_cast<int>(c.status), c.relaxed_mask, c.joint, saturated);
        },
        "model"_a, "q"_a, "x"_a, "qd"_a, "slack"_a,
        "control_command into the caller's qd (7,) and slack (4,): (status, relaxed_mask, joint, "
        "saturated_mask).");

  // DAQP from C++ on the workspace's buffers (daqp_direct.hpp)
  using ControlDaqp = daqp_direct::Solver<kQPVars, kQPVars + kRows>;
  nb::class_<ControlDaqp>(m, "DaqpDirect",
                          "A DAQP workspace (the daqp wheel's own solver, called from C++) reading "
                          "a ControlWorkspace's QP in place; x: the last solution (view).")
      .def("__init__",
           [](ControlDaqp* self, ControlWorkspace& w, const std::string& library,
              double primal_tol, int iter_limit, double time_limit,
              nb::ndarray<const int, nb::numpy, nb::shape<kQPVars + kRows>, nb::c_contig,
                          nb::device::cpu> cold_sense) {
             new (self) ControlDaqp(library, w.H.data(), w.g.data(), w.C.data(),
                                    w.bounds_upper.data(), w.bounds_lower.data(), primal_tol,
                                    iter_limit, time_limit, cold_sense.data());
           },
           "workspace"_a, "library"_a, "primal_tol"_a, "iter_limit"_a, "time_limit"_a,
           "cold_sense"_a,
           nb::keep_alive<1, 2>())
      .def_prop_ro("x",
                   [](ControlDaqp& s) {
                     return nb::ndarray<nb::numpy, double, nb::ndim<1>>(s.x, {size_t(kQPVars)});
                   },
                   nb::rv_policy::reference_internal);
  m.def("daqp_direct_solve",
        [](ControlDaqp& s, bool warm) {
          const auto r = s.solve(warm);
          return nb::make_tuple(r.first, r.second);
        },
        "solver"_a, "warm"_a,
        "DaqpQP.solve's update and solve: (exitflag, iterations), the solution in solver.x; "
        "warm: from the previous solve's active set, else from the cold sense.");

  m.def("control_cycle",
        [](const ControlModel& model, ControlWorkspace& ws, ControlDaqp& daqp, QIn q,
           VecIn<3> position, std::optional<VecIn<3>> direction, VecIn<3> velocity,
           VecIn<3> angular_velocity, bool warm, long long budget_ns, bool thread_clock,
           Array<double, kJoints> qd, Array<double, kGroups> slack) {
          check_workspace(model, ws);
          CycleResult r;
          if (q.shape(0) == kJoints) {
            const ControlTarget t = control_target(position, direction, velocity, angular_velocity);
            CycleSolver solver;
            solver.self = &daqp;
            solver.solve = [](void* self, bool warm_start, int* iterations) {
              const auto out = static_cast<ControlDaqp*>(self)->solve(warm_start);
              *iterations = out.second;
              return out.first == 1;
            };
            solver.x = daqp.x;
            r = control_cycle(model, Eigen::Map<const Vector7d>(q.data()), t, ws, solver, warm,
                              CycleBudget{budget_ns, thread_clock});
            Eigen::Map<Vector7d>{qd.data()} = r.command.qd;
            Eigen::Map<Eigen::Vector4d>{slack.data()} = r.command.slack;
          }
          const Clearances& c = ws.clearances;
          return nb::make_tuple(static_cast<int>(r.outcome), static_cast<int>(r.qp_status),
                                r.iterations, r.warm, static_cast<int>(r.command.status),
                                r.command.relaxed_mask, r.command.joint, r.saturated,
                                c.rcm_error, c.retina, c.lens, c.light_pipe, ws.position_error,
                                ws.direction_error);
        },
        "model"_a, "workspace"_a, "daqp"_a, "q"_a, "position"_a, "direction"_a.none(),
        "velocity"_a, "angular_velocity"_a, "warm"_a, "budget_ns"_a, "thread_clock"_a, "qd"_a,
        "slack"_a,
        "One control cycle in the core (Controller.step's fast path, control_cycle.cpp): the QP "
        "built at q, solved by DAQP (warm when warm; a cold retry), within budget_ns on the "
        "thread's (thread_clock) or the wall clock, and checked; the command into qd (7,) and "
        "slack (4,) m/s. (outcome, qp_status, iterations, warm, command_status, relaxed_mask, "
        "joint, saturated_mask, rcm_error, retina, lens, light_pipe, position_error, "
        "direction_error); outcome as sheris::CycleOutcome: 0 command, 1 bad input (qp_status 1 "
        "q, 2 target), 2 QP data not finite, 3 deadline before the solve, 4 deadline after a "
        "failed warm start, 5 fault (joint), 6 not solved.");

  m.def("control_velocity_bounds",
        [](const ControlModel& model, const Vector7d& q) {
          Vector7d lo, hi;
          velocity_bounds(model, q, lo, hi);
          return nb::make_tuple(lo, hi);
        },
        "model"_a, "q"_a, "The joint speed box (lo, hi) at q (m/s, rad/s).");

  m.def("control_clearances",
        [](const ControlModel& model, nb::ndarray<const double, nb::numpy, nb::shape<-1, 4, 4>, nb::c_contig, nb::device::cpu> frames,
           const Eigen::Vector3d& e) {
          const int n = static_cast<int>(frames.shape(0));
          std::vector<Eigen::Isometry3d> F(n);
          for (int k = 0; k < n; ++k) F[k].matrix() = Eigen::Map<const Matrix4dRow>(frames.data() + 16 * k);
          return clearance_tuple(clearances_from_frames(model, F.data(), n, e));
        },
        "model"_a, "frames"_a, "rcm_error_vector"_a,
        "(rcm_error, retina, lens, light_pipe) in m from link frames (F x 4 x 4) and the RCM "
        "error vector.");

  m.def("control_piece_distances",
        [](const ControlModel& model, nb::ndarray<const double, nb::numpy, nb::shape<-1, 4, 4>, nb::c_contig, nb::device::cpu> frames) {
          const int n = static_cast<int>(frames.shape(0));
          std::vector<Eigen::Isometry3d> F(n);
          for (int k = 0; k < n; ++k) F[k].matrix() = Eigen::Map<const Matrix4dRow>(frames.data() + 16 * k);
          std::vector<std::array<PieceDistance, 2>> pieces;
          piece_distances_from_frames(model, F.data(), n, pieces);
          const size_t P = pieces.size();
          double* dist = new double[2 * P];
          double* s = new double[2 * P];
          double* point = new double[6 * P];
          double* grad = new double[6 * P];
          for (size_t k = 0; k < P; ++k)
            for (size_t kind = 0; kind < 2; ++kind) {
              const PieceDistance& d = pieces[k][kind];
              const size_t i = kind * P + k;
              dist[i] = d.distance;
              s[i] = d.s;
              Eigen::Map<Eigen::Vector3d>{point + 3 * i} = d.point;
              Eigen::Map<Eigen::Vector3d>{grad + 3 * i} = d.gradient;
            }
          return nb::make_tuple(owned_array(dist, {2, P}), owned_array(s, {2, P}),
                                owned_array(point, {2, P, 3}), owned_array(grad, {2, P, 3}));
        },
        "model"_a, "frames"_a,
        "(distance (2, P), s (2, P), point (2, P, 3), gradient (2, P, 3)) of the snake's P "
        "rigid pieces (snake points k, k + 1) from link frames (F x 4 x 4): row 0 the lens "
        "(signed, m), row 1 the light pipe's axis segment (m); s in [0, 1] where along the piece "
        "the minimum is, the point there (base frame) and the distance's gradient.");

  m.def("control_lens_distance",
        [](const ControlModel& model, BatchIn<3> points) {
          const size_t n = points.shape(0);
          double* dist = new double[n];
          double* normal = new double[3 * n];
          for (size_t k = 0; k < n; ++k) {
            const LensDistance d =
                lens_distance(model, Eigen::Map<const Eigen::Vector3d>(points.data() + 3 * k));
            dist[k] = d.distance;
            Eigen::Map<Eigen::Vector3d>{normal + 3 * k} = d.normal;
          }
          return nb::make_tuple(owned_array(dist, {n}), owned_array(normal, {n, 3}));
        },
        "model"_a, "points"_a,
        "(distance (N,), normal (N, 3)): the signed distance (m, negative inside) of points "
        "(N, 3, base frame) to the lens ellipsoid and its gradient, the outward unit normal at "
        "the closest surface point.");

  m.def("control_segment_lens_distance",
        [](const ControlModel& model, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
          const SegmentLensDistance s = segment_lens_distance(model, a, b);
          return nb::make_tuple(s.d.distance, s.t, s.point, s.d.normal);
        },
        "model"_a, "a"_a, "b"_a,
        "(distance, t, point, normal): the smallest signed lens distance (m) over the segment "
        "[a, b] (base frame), its parameter in [0, 1], the point and the distance's gradient "
        "there.");
}


// ---- the simulation's per-step work (sheris/sim.hpp) ------------------------------------------
using SimArray = nb::ndarray<double, nb::numpy, nb::c_contig, nb::device::cpu>;
using SimBlock = nb::ndarray<double, nb::numpy, nb::shape<-1, sim::kRowWidth>, nb::c_contig,
                             nb::device::cpu>;

// The core stepper and the arrays it points into (kept alive as long as it is).
struct SimStepper {
  std::vector<SimArray> arrays;
  SimBlock block;
  std::optional<sim::Stepper> core;
};

void check_rows(const char* name, const SimArray& a, size_t width, int index) {
  if (index < 0 || a.ndim() != 2 || a.shape(1) != width ||
      static_cast<size_t>(index) >= a.shape(0))
    throw std::invalid_argument(std::string(name) + ": index " + std::to_string(index) +
                                " outside the array (or its shape is not (n, " +
                                std::to_string(width) + "))");
}

void bind_sim(nb::module_& m) {
  nb::class_<SimStepper>(m, "SimStepper",
                         "The simulation's per-step work on MuJoCo's data (sheris/sim.hpp).")
      .def("__init__",
           [](SimStepper* self, const Model& model, nb::dict options, nb::dict views,
              nb::dict indices) {
             new (self) SimStepper();
             auto opt = [&](const char* k) { return nb::cast<double>(options[k]); };
             sim::Options o;
             o.timestep = opt("timestep");
             o.sensor_steps = nb::cast<int>(options["sensor_steps"]);
             o.sclera_stiffness = opt("sclera_stiffness"), o.sclera_damping = opt("sclera_damping");
             o.retina_stiffness = opt("retina_stiffness"), o.retina_damping = opt("retina_damping");
             o.trocar_radius = opt("trocar_radius");
             o.eye_rotation = nb::cast<bool>(options["eye_rotation"]);
             o.coupled = nb::cast<bool>(options["coupled"]);
             if (options.contains("flexural_rigidity")) o.flexural_rigidity = opt("flexural_rigidity");
             auto index = [&](const char* k) { return nb::cast<int>(indices[k]); };
             auto list = [&](const char* k) { return nb::cast<std::vector<int>>(indices[k]); };
             sim::Indices ix;
             ix.qadr = index("qadr"), ix.dadr = index("dadr"), ix.tool = index("tool");
             ix.tip_body = index("tip_body"), ix.eye_body = index("eye_body");
             ix.tip_site = index("tip_site"), ix.trocar_site = index("trocar_site");
             ix.robot_root = index("robot_root"), ix.eye_root = index("eye_root");
             ix.eye_qadr = index("eye_qadr");
             ix.snake_bodies = list("snake_bodies"), ix.tool_dofs = list("tool_dofs");
             ix.tip_dofs = list("tip_dofs"), ix.eye_dofs = list("eye_dofs");
             auto view = [&](const char* k) {
               SimArray a = nb::cast<SimArray>(views[k]);
               self->arrays.push_back(a);
               return a;
             };
             SimArray qpos = view("qpos"), qvel = view("qvel"), ctrl = view("ctrl");
             SimArray xpos = view("xpos"), xmat = view("xmat"), site_xpos = view("site_xpos");
             SimArray site_xmat = view("site_xmat"), cvel = view("cvel"), cdof = view("cdof");
             SimArray com = view("subtree_com"), qfrc = view("qfrc_applied");
             const int nv = static_cast<int>(qfrc.size());
             // Every index the stepper follows must lie inside its array.
             if (qvel.size() != static_cast<size_t>(nv) || ix.dadr < 0 || ix.dadr + kJoints > nv ||
                 ix.qadr < 0 || static_cast<size_t>(ix.qadr + kJoints) > qpos.size() ||
                 ctrl.size() < static_cast<size_t>(kJoints))
               throw std::invalid_argument("qadr, dadr: the 7 joints must lie inside qpos and qvel "
                                           "(got qadr " + std::to_string(ix.qadr) + ", dadr " +
                                           std::to_string(ix.dadr) + ", nv " + std::to_string(nv) +
                                           "), and ctrl hold 7 commands");
             if (o.eye_rotation && (ix.eye_qadr < 0 ||
                                    static_cast<size_t>(ix.eye_qadr + 4) > qpos.size()))
               throw std::invalid_argument("eye_qadr: outside qpos");
             for (auto [name, b] : {std::pair{"tool", ix.tool}, {"tip_body", ix.tip_body},
                                    {"eye_body", ix.eye_body}, {"robot_root", ix.robot_root},
                                    {"eye_root", ix.eye_root}}) {
               check_rows(name, xpos, 3, b), check_rows(name, xmat, 9, b);
               check_rows(name, cvel, 6, b), check_rows(name, com, 3, b);
             }
             for (int b : ix.snake_bodies) check_rows("snake_bodies", xpos, 3, b);
             for (auto [name, s] : {std::pair{"tip_site", ix.tip_site}, {"trocar_site", ix.trocar_site}})
               check_rows(name, site_xpos, 3, s), check_rows(name, site_xmat, 9, s);
             for (auto [name, dofs] : {std::pair{"tool_dofs", &ix.tool_dofs},
                                       {"tip_dofs", &ix.tip_dofs}, {"eye_dofs", &ix.eye_dofs}})
               for (int j : *dofs) check_rows(name, cdof, 6, j);
             sim::Views v;
             v.qpos = qpos.data(), v.qvel = qvel.data(), v.ctrl = ctrl.data();
             v.xpos = xpos.data(), v.xmat = xmat.data(), v.site_xpos = site_xpos.data();
             v.site_xmat = site_xmat.data(), v.cvel = cvel.data(), v.cdof = cdof.data();
             v.subtree_com = com.data(), v.qfrc_applied = qfrc.data(), v.nv = nv;
             self->core.emplace(model, o, v, std::move(ix));
           },
           "model"_a, "options"_a, "views"_a, "indices"_a)
      .def("update", [](SimStepper& s) { s.core->update(); },
           "Tissue forces for the current state, into qfrc_applied.")
      .def("sample", [](SimStepper& s) { s.core->sample(); },
           "Write the current sample into the next row of the block.")
      .def("advance", [](SimStepper& s) { return s.core->advance(); },
           "After a MuJoCo step: count it, update, sample at the sensor rate; True when the "
           "block is full.")
      .def("set_block",
           [](SimStepper& s, SimBlock block, int rows) {
             s.core->set_block(block.data(), static_cast<int>(block.shape(0)), rows);
             s.block = block;
           },
           "block"_a, "rows"_a)
      .def_prop_ro("rows", [](const SimStepper& s) { return s.core->rows(); })
      .def_prop_rw("steps", [](const SimStepper& s) { return s.core->steps; },
                   [](SimStepper& s, std::int64_t n) { s.core->steps = n; })
      .def_prop_ro("rcm_error", [](const SimStepper& s) { return s.core->rcm_error; })
      .def_prop_ro("tip_pose",
                   [](SimStepper& s) {
                     return nb::ndarray<nb::numpy, const double, nb::shape<4, 4>>(
                         s.core->tip_pose, {4, 4}, nb::handle());
                   },
                   nb::rv_policy::reference_internal)
      .def_prop_ro("tip_force",
                   [](SimStepper& s) {
                     return nb::ndarray<nb::numpy, const double, nb::shape<3>>(
                         s.core->tip_force, {3}, nb::handle());
                   },
                   nb::rv_policy::reference_internal)
      .def_prop_ro("sclera_force",
                   [](SimStepper& s) {
                     return nb::ndarray<nb::numpy, const double, nb::shape<3>>(
                         s.core->sclera_force, {3}, nb::handle());
                   },
                   nb::rv_policy::reference_internal);
  m.def("sim_shaft_in_port",
        [](const Eigen::Vector3d& origin, const Eigen::Vector3d& axis,
           const Eigen::Vector3d& trocar, double shaft_length, double port_radius) {
          return sim::shaft_in_port(origin, axis, trocar, shaft_length, port_radius);
        },
        "origin"_a, "axis"_a, "trocar"_a, "shaft_length"_a, "port_radius"_a);
  m.def("sim_sphere_entry",
        [](BatchIn<3> points, const Eigen::Vector3d& centre,
           double radius) -> std::optional<Eigen::Vector3d> {
          std::vector<Eigen::Vector3d> p(points.shape(0));
          for (size_t i = 0; i < p.size(); ++i) p[i] = Eigen::Vector3d(points.data() + 3 * i);
          Eigen::Vector3d entry;
          if (p.empty() || !sim::sphere_entry(p.data(), static_cast<int>(p.size()), centre,
                                              radius, &entry))
            return std::nullopt;
          return entry;
        },
        "points"_a, "centre"_a, "radius"_a);
}

// ---- the FBG instrument's one-sample path (sheris/fbg.hpp) -------------------------------------
// sheris.force validates the inputs (and builds these models once); the calls here check only
// finiteness and report it, so the Python layer names the bad field with its own checks. Outputs
// go into arrays the caller made: cheaper than handing new arrays out.

template <int N>
using FbgOut = Array<double, N>;
using FbgFlags = Array<bool, 1 + fbg::kGratings>;

struct FbgSensorCore {
  const Model* model;
  fbg::SensorModel s;
};
struct FbgEstimatorCore {
  const Model* model;
  fbg::EstimatorModel e;
};

void shaft_of(fbg::Shaft& k, const Model& model, const Eigen::Matrix3d& R0_t,
              const Eigen::Vector3d& p0, const Eigen::Vector3d& trocar) {
  k.snake_base_zero = fbg::snake_base_at_zero(model);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) k.R0_t[i][j] = R0_t(i, j);
    k.p0[i] = p0[i];
    k.trocar[i] = trocar[i];
  }
}

using FbgMatrices = std::vector<Eigen::Matrix<double, 3, 2>>;

using Out1 = nb::ndarray<nb::numpy, double, nb::ndim<1>>;
using Out2 = nb::ndarray<nb::numpy, double, nb::ndim<2>>;

// fbg_estimate's work on given buffers: the estimate of shifts x at q (finite), geometry g.
std::int64_t estimate_into(const FbgEstimatorCore& c, const double* x, const fbg::ShaftColumns& g,
                           const Eigen::Map<const Vector7d>& q, double variance, int dead,
                           double* values, bool* flags) {
  bool dead_mask[fbg::kGratings];
  for (int k = 0; k < fbg::kGratings; ++k) dead_mask[k] = (dead >> k) & 1;
  fbg::Estimate e;
  fbg::solve(c.e, x, g, variance, dead_mask, e);
  if (!fbg::within_limits(c.e, q)) fbg::mark_out_of_limits(e);
  std::copy(e.values, e.values + fbg::kEstimateValues, values);
  flags[0] = e.observable;
  std::copy(e.bad, e.bad + fbg::kGratings, flags + 1);
  return e.status;
}

struct FbgReadout {
  const FbgSensorCore* sensor;
  const FbgEstimatorCore* estimator;
  bool same_shaft;  // one geometry serves both (the same robot's numbers)
  double shifts[fbg::kGratings];
  double values[fbg::kEstimateValues];
  bool flags[1 + fbg::kGratings];
  double variance = 0.0;  // fbg_read's (OneSampleReadout's noise model)
};

// fbg_readout's work: the status, or -1 (buffers untouched) unless q and both forces are finite.
std::int64_t readout_into(FbgReadout& r, const double* q, const double* f_tip,
                          const double* f_sclera, double variance, int dead, const double dT[3],
                          const double* noise) {
  if (!finite(q, 7) || !finite(f_tip, 3) || !finite(f_sclera, 3)) return -1;
  const Eigen::Map<const Vector7d> qv(q);
  const fbg::ShaftColumns g = fbg::shaft_columns(*r.sensor->model, r.sensor->s.shaft, qv);
  fbg::wavelength_shifts(r.sensor->s, g, f_tip, f_sclera, dT, r.shifts);
  if (noise)  // sensor.py's _finish: the noise, then the band edge
    for (int k = 0; k < fbg::kGratings; ++k) r.shifts[k] += noise[k];
  fbg::clamp_to_band(r.sensor->s.saturation, r.shifts);
  const fbg::ShaftColumns g2 =
      r.same_shaft ? g : fbg::shaft_columns(*r.estimator->model, r.estimator->e.shaft, qv);
  return estimate_into(*r.estimator, r.shifts, g2, qv, variance, dead, r.values, r.flags);
}

bool same_shaft(const FbgSensorCore& s, const FbgEstimatorCore& e) {
  const fbg::Shaft &a = s.s.shaft, &b = e.e.shaft;
  return s.model == e.model && std::memcmp(a.R0_t, b.R0_t, sizeof a.R0_t) == 0 &&
         std::memcmp(a.p0, b.p0, sizeof a.p0) == 0 &&
         std::memcmp(a.trocar, b.trocar, sizeof a.trocar) == 0 &&
         a.snake_base_zero.matrix() == b.snake_base_zero.matrix();
}

struct FbgMonitorStepper {
  fbg::MonitorSettings s;
  fbg::MonitorState st;
};

void bind_fbg(nb::module_& m) {
  nb::class_<FbgSensorCore>(m, "FbgSensorCore",
                            "The FBG forward model's numbers (sheris.force.sensor), immutable.")
      .def("__init__",
           [](FbgSensorCore* self, const Model& model, const Eigen::Matrix3d& R0_t,
              const Eigen::Vector3d& p0, const Eigen::Vector3d& trocar, const Eigen::Vector3d& a,
              double lever_I, const FbgMatrices& K, const Eigen::Matrix<double, 9, 1>& bias,
              double c_T, double saturation) {
             if (K.size() != 3) throw std::invalid_argument("K: expected 3 matrices (3 x 2)");
             FbgSensorCore c{&model, {}};
             shaft_of(c.s.shaft, model, R0_t, p0, trocar);
             for (int j = 0; j < 3; ++j) {
               c.s.a[j] = a[j];
               for (int r = 0; r < 3; ++r)
                 for (int k = 0; k < 2; ++k) c.s.K[j][r][k] = K[j](r, k);
             }
             for (int k = 0; k < fbg::kGratings; ++k) c.s.bias[k] = bias[k];
             c.s.lever_I = lever_I, c.s.c_T = c_T, c.s.saturation = saturation;
             new (self) FbgSensorCore(c);
           },
           "model"_a, "R0_t"_a, "p0"_a, "trocar"_a, "segment_positions"_a, "lever_I"_a, "K"_a,
           "bias"_a, "temperature_coefficient"_a, "saturation"_a, nb::keep_alive<1, 2>());

  m.def("fbg_shifts",
        [](const FbgSensorCore& c, FbgOut<fbg::kGratings> out, VecIn<7> q, VecIn<3> f_tip,
           VecIn<3> f_sclera, double t0, double t1, double t2, bool clamp) {
          if (!finite(q.data(), 7) || !finite(f_tip.data(), 3) || !finite(f_sclera.data(), 3))
            return false;
          const double dT[3] = {t0, t1, t2};
          const fbg::ShaftColumns g =
              fbg::shaft_columns(*c.model, c.s.shaft, Eigen::Map<const Vector7d>(q.data()));
          fbg::wavelength_shifts(c.s, g, f_tip.data(), f_sclera.data(), dT, out.data());
          if (clamp) fbg::clamp_to_band(c.s.saturation, out.data());
          return true;
        },
        "sensor"_a, "out"_a, "q"_a, "tip_force_in_tip"_a, "sclera_force_in_base"_a, "t0"_a,
        "t1"_a, "t2"_a, "clamp"_a,
        "The 9 shifts (m) of one sample into out (9,): False (out untouched) unless q, the tip "
        "force (T) and the sclera force (B) are finite; clamp: to the band edge (else the "
        "caller adds its noise first).");

  m.def("fbg_sim_shifts",
        [](const FbgSensorCore& c, FbgOut<fbg::kGratings> out, VecIn<7> q, VecIn<16> tip_pose,
           VecIn<3> f_tip_in_base, VecIn<3> f_sclera, double t0, double t1, double t2, bool clamp) {
          if (!finite(q.data(), 7) || !finite(tip_pose.data(), 16) || !finite(f_tip_in_base.data(), 3))
            return false;
          const double dT[3] = {t0, t1, t2};
          const fbg::ShaftColumns g =
              fbg::shaft_columns(*c.model, c.s.shaft, Eigen::Map<const Vector7d>(q.data()));
          if (!(g.dist < 0.0) && !finite(f_sclera.data(), 3)) return false;
          // the tip force into T by the sample's own tip pose (rows of the 4x4, row-major)
          const double* T = tip_pose.data();
          const double* f = f_tip_in_base.data();
          double f_tip[3];
          for (int i = 0; i < 3; ++i) f_tip[i] = T[i] * f[0] + T[4 + i] * f[1] + T[8 + i] * f[2];
          // the trocar seen beyond the snake base: no shaft to carry a sclera force
          const double zero[3] = {0.0, 0.0, 0.0};
          fbg::wavelength_shifts(c.s, g, f_tip, g.dist < 0.0 ? zero : f_sclera.data(), dT,
                                 out.data());
          if (clamp) fbg::clamp_to_band(c.s.saturation, out.data());
          return true;
        },
        "sensor"_a, "out"_a, "q"_a, "tip_pose"_a, "tip_force_in_base"_a,
        "sclera_force_in_base"_a, "t0"_a, "t1"_a, "t2"_a, "clamp"_a,
        "fbg_shifts for a simulation sample: the tip force in B turned into T by the sample's "
        "tip pose (16, row-major 4x4), no sclera force where dist < 0 (sheris.sim.sensors); "
        "False (out untouched) if an input it uses is not finite.");

  nb::class_<FbgEstimatorCore>(m, "FbgEstimatorCore",
                               "The FBG estimator's numbers (sheris.force.closed_form), immutable.")
      .def("__init__",
           [](FbgEstimatorCore* self, const Model& model, const Eigen::Matrix3d& R0_t,
              const Eigen::Vector3d& p0, const Eigen::Vector3d& trocar, const FbgMatrices& W,
              const Eigen::Matrix3d& cov, const Eigen::Matrix<double, 9, 1>& bias,
              const Eigen::Vector3d& a, double saturation, bool zero_is_dead,
              const Eigen::Matrix<double, 9, 1>& lever_constants, const Eigen::Matrix<double, 5, 1>& settings,
              const Vector7d& lower, const Vector7d& upper) {
             if (W.size() != 3) throw std::invalid_argument("W: expected 3 blocks (3 x 2)");
             FbgEstimatorCore c{&model, {}};
             fbg::EstimatorModel& e = c.e;
             shaft_of(e.shaft, model, R0_t, p0, trocar);
             for (int j = 0; j < 3; ++j) {
               e.a[j] = a[j];
               for (int r = 0; r < 3; ++r) {
                 for (int k = 0; k < 2; ++k) e.W[j][r][k] = W[j](r, k);
                 e.cov[j][r] = cov(j, r);
               }
             }
             for (int k = 0; k < fbg::kGratings; ++k) e.bias[k] = bias[k], e.lever_constants[k] = lever_constants[k];
             e.saturation = saturation, e.zero_is_dead = zero_is_dead;
             e.axial_std_limit = settings[0], e.depth_force_threshold = settings[1];
             e.axial_force_bound = settings[2], e.drift_limit = settings[3];
             e.mismatch_sigma = settings[4];
             for (int i = 0; i < kJoints; ++i) e.lower[i] = lower[i], e.upper[i] = upper[i];
             new (self) FbgEstimatorCore(c);
           },
           "model"_a, "R0_t"_a, "p0"_a, "trocar"_a, "W"_a, "cov"_a, "bias"_a,
           "segment_positions"_a, "saturation"_a, "zero_is_dead"_a, "lever_constants"_a,
           "settings"_a, "lower"_a, "upper"_a, nb::keep_alive<1, 2>());

  m.def("fbg_estimate",
        [](const FbgEstimatorCore& c, FbgOut<fbg::kEstimateValues> values, FbgFlags flags,
           VecIn<fbg::kGratings> shifts, VecIn<7> q, double variance, int dead) -> std::int64_t {
          const Eigen::Map<const Vector7d> qv(q.data());
          if (!finite(q.data(), 7)) return -1;
          bool dead_mask[fbg::kGratings];
          for (int k = 0; k < fbg::kGratings; ++k) dead_mask[k] = (dead >> k) & 1;
          const fbg::ShaftColumns g = fbg::shaft_columns(*c.model, c.e.shaft, qv);
          fbg::Estimate e;
          fbg::solve(c.e, shifts.data(), g, variance, dead_mask, e);
          if (!fbg::within_limits(c.e, qv)) fbg::mark_out_of_limits(e);
          std::copy(e.values, e.values + fbg::kEstimateValues, values.data());
          bool* f = flags.data();
          f[0] = e.observable;
          std::copy(e.bad, e.bad + fbg::kGratings, f + 1);
          return e.status;
        },
        "estimator"_a, "values"_a, "flags"_a, "shifts"_a, "q"_a, "variance"_a, "dead"_a,
        "One estimate: its 23 numbers into values (tip, tip std, lever, sclera, sclera std, "
        "contact (3 each), axial std, depth, depth std, locating force, kinematic dist), "
        "axial_observable and the 9 bad gratings into flags (10,); returns the status, or -1 "
        "(outputs untouched) unless q is finite. dead: bit k for grating k known dead; variance: "
        "the grating noise's (m^2).");

  m.def("fbg_shaft_columns",
        [](const FbgEstimatorCore& c, FbgOut<25> out, VecIn<7> q) {
          if (!finite(q.data(), 7)) return false;
          const fbg::ShaftColumns g =
              fbg::shaft_columns(*c.model, c.e.shaft, Eigen::Map<const Vector7d>(q.data()));
          double* o = out.data();
          std::copy(g.p, g.p + 3, o);
          for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j) o[3 + 3 * i + j] = g.R_st[i][j], o[12 + 3 * i + j] = g.R_bs[i][j];
          std::copy(g.s, g.s + 3, o + 21);
          o[24] = g.dist;
          return true;
        },
        "estimator"_a, "out"_a, "q"_a,
        "The shaft geometry at q into out (25,): tip in S (3), R_ST (9, rows), R_BS (9), S in B "
        "(3), dist; False unless q is finite.");

  nb::class_<fbg::MonitorModel>(m, "FbgMonitorCore",
                                "ForceMonitor's model numbers (sheris.force.monitor), immutable.")
      .def("__init__",
           [](fbg::MonitorModel* self, const FbgMatrices& K, const Eigen::Vector3d& a,
              double lever_I, const Eigen::Matrix<double, 9, 1>& bias) {
             if (K.size() != 3) throw std::invalid_argument("K: expected 3 matrices (3 x 2)");
             fbg::MonitorModel mm;
             for (int j = 0; j < 3; ++j) {
               mm.a[j] = a[j];
               for (int r = 0; r < 3; ++r)
                 for (int k = 0; k < 2; ++k) mm.K[j][r][k] = K[j](r, k);
             }
             for (int k = 0; k < fbg::kGratings; ++k) mm.bias[k] = bias[k];
             mm.lever_I = lever_I;
             new (self) fbg::MonitorModel(mm);
           },
           "K"_a, "segment_positions"_a, "lever_I"_a, "bias"_a);

  m.def("fbg_monitor_evidence",
        [](const FbgEstimatorCore& c, const fbg::MonitorModel& mm, FbgOut<24> out,
           VecIn<fbg::kGratings> x, VecIn<7> q, double sigma, int bad, int warm, double pred0,
           double pred1, double pred2, double n0, double n1, double n2) {
          if (!finite(q.data(), 7)) return false;
          const fbg::ShaftColumns g =
              fbg::shaft_columns(*c.model, c.e.shaft, Eigen::Map<const Vector7d>(q.data()));
          bool bad_mask[fbg::kGratings], warm_mask[3], usable[3];
          for (int k = 0; k < fbg::kGratings; ++k) bad_mask[k] = (bad >> k) & 1;
          for (int j = 0; j < 3; ++j) warm_mask[j] = (warm >> j) & 1;
          const double pred[3] = {pred0, pred1, pred2}, n_eff[3] = {n0, n1, n2};
          double* o = out.data();
          if (!fbg::monitor_evidence(mm, x.data(), g.p, g.dist, sigma, bad_mask, warm_mask, pred,
                                     n_eff, o, o + 9, o + 18, usable))
            return false;
          for (int j = 0; j < 3; ++j) o[21 + j] = usable[j] ? 1.0 : 0.0;
          return true;
        },
        "estimator"_a, "monitor"_a, "out"_a, "shifts"_a, "q"_a, "sigma"_a, "bad"_a, "warm"_a,
        "pred0"_a, "pred1"_a, "pred2"_a, "n_eff0"_a, "n_eff1"_a, "n_eff2"_a,
        "ForceMonitor's evidence of one sample into out (24,): per grating the increments of "
        "the likelihood ratio's sums (9 signature . evidence, 9 |signature|^2; 0 for bad "
        "gratings), the 3 common modes (m), 3 usable flags (1.0/0.0). bad: bit k for grating k; "
        "warm: bit j when segment j's baseline is trusted; pred, n_eff: its prediction (m) and "
        "sample count. False if q is not finite, every grating is bad, or the common modes' "
        "covariance is not positive definite.");

  // ---- the lean one-sample path: sensor and estimate in one call, into buffers made once
  nb::class_<FbgReadout>(m, "FbgReadout",
                         "A sensor and an estimator (made from the same robot) with the buffers "
                         "of one sample: shifts (9,), values (23,), flags (10,), as for "
                         "fbg_shifts and fbg_estimate; rewritten by every fbg_readout.")
      .def("__init__",
           [](FbgReadout* self, const FbgSensorCore& s, const FbgEstimatorCore& e) {
             new (self) FbgReadout{&s, &e, same_shaft(s, e), {}, {}, {}, 0.0};
           },
           "sensor"_a, "estimator"_a, nb::keep_alive<1, 2>(), nb::keep_alive<1, 3>())
      .def_rw("variance", &FbgReadout::variance, "fbg_read's variance (fbg_estimate's)")
      .def_prop_ro("shifts", [](FbgReadout& r) { return Out1(r.shifts, {fbg::kGratings}); },
                   nb::rv_policy::reference_internal)
      .def_prop_ro("values", [](FbgReadout& r) { return Out1(r.values, {fbg::kEstimateValues}); },
                   nb::rv_policy::reference_internal)
      .def_prop_ro("flags",
                   [](FbgReadout& r) {
                     return nb::ndarray<nb::numpy, bool, nb::ndim<1>>(r.flags, {1 + fbg::kGratings});
                   },
                   nb::rv_policy::reference_internal);

  m.def("fbg_readout",
        [](FbgReadout& r, VecIn<7> q, VecIn<3> f_tip, VecIn<3> f_sclera, double variance, int dead,
           double t0, double t1, double t2, std::optional<VecIn<fbg::kGratings>> noise)
            -> std::int64_t {
          const double dT[3] = {t0, t1, t2};
          return readout_into(r, q.data(), f_tip.data(), f_sclera.data(), variance, dead, dT,
                              noise ? noise->data() : nullptr);
        },
        "readout"_a, "q"_a, "tip_force_in_tip"_a, "sclera_force_in_base"_a, "variance"_a,
        "dead"_a, "t0"_a = 0.0, "t1"_a = 0.0, "t2"_a = 0.0, "noise"_a = nb::none(),
        "One sample's shifts (fbg_shifts, clamped; noise (9,) m added before the band edge) and "
        "their estimate (fbg_estimate) into the readout's buffers, the geometry computed once: "
        "the status, or -1 (buffers untouched) unless q and both forces are finite.");
  // OneSampleReadout's call without noise: four positional arguments (nanobind's cheapest
  // call) read in place, the variance the readout's own.
  m.def("fbg_read",
        [](FbgReadout& r, nb::handle q, nb::handle f_tip, nb::handle f_sclera,
           nb::handle temperature_change) -> std::int64_t {
          auto vector = [](nb::handle h, Py_ssize_t n) {  // the array's data, or nullptr
            std::size_t size;
            return static_cast<const double*>(
                fast_array::direct(h.ptr(), fast_array::types().float64, false, n, &size));
          };
          const double *qp = vector(q, 7), *tp = vector(f_tip, 3), *sp = vector(f_sclera, 3);
          if (!qp || !tp || !sp || !PyFloat_CheckExact(temperature_change.ptr())) return -2;
          const double t = PyFloat_AS_DOUBLE(temperature_change.ptr());
          if (!std::isfinite(t)) return -2;
          const double dT[3] = {t, t, t};
          return readout_into(r, qp, tp, sp, r.variance, 0, dT, nullptr);
        },
        "One sample as fbg_readout with the readout's variance, no grating declared dead, one "
        "temperature change (a float, K) and no noise, for q (7,), tip_force_in_tip (3,) and "
        "sclera_force_in_base (3,) float64 C-contiguous numpy arrays: the status; -1 (buffers "
        "untouched) unless q and both forces are finite; -2 (untouched) for any other kind of "
        "argument (fbg_readout takes those).");

  // ---- ForceMonitor's step on its state
  nb::class_<FbgMonitorStepper>(m, "FbgMonitorState",
                                "ForceMonitor's settings and mutable state; the arrays are views "
                                "of the state (ForceMonitor's _A, _C, _level, ...).")
      .def("__init__",
           [](FbgMonitorStepper* self, double forgetting, double threshold, double isolation,
              double level_gain, double trend_gain, double baseline, double max_trend,
              double saturation, int stuck_samples, int warmup, int dead) {
             fbg::MonitorSettings s{forgetting, threshold, isolation, level_gain, trend_gain,
                                    baseline, max_trend, saturation, stuck_samples, warmup, {}};
             for (int k = 0; k < fbg::kGratings; ++k) s.declared_dead[k] = (dead >> k) & 1;
             new (self) FbgMonitorStepper{s, {}};
             fbg::monitor_reset(self->s, self->st);
           },
           "forgetting"_a, "threshold"_a, "isolation"_a, "level_gain"_a, "trend_gain"_a,
           "baseline"_a, "max_trend"_a, "saturation"_a, "stuck_samples"_a, "warmup"_a,
           "declared_dead"_a)
      .def("reset", [](FbgMonitorStepper& m) { fbg::monitor_reset(m.s, m.st); })
      .def_prop_ro("A", [](FbgMonitorStepper& m) { return Out2(&m.st.A[0][0], {2, fbg::kGratings}); },
                   nb::rv_policy::reference_internal)
      .def_prop_ro("C", [](FbgMonitorStepper& m) { return Out2(&m.st.C[0][0], {2, fbg::kGratings}); },
                   nb::rv_policy::reference_internal)
      .def_prop_ro("level", [](FbgMonitorStepper& m) { return Out1(m.st.level, {3}); },
                   nb::rv_policy::reference_internal)
      .def_prop_ro("trend", [](FbgMonitorStepper& m) { return Out1(m.st.trend, {3}); },
                   nb::rv_policy::reference_internal)
      .def_prop_ro("sums", [](FbgMonitorStepper& m) { return Out2(&m.st.sums[0][0], {3, 5}); },
                   nb::rv_policy::reference_internal)
      .def_prop_ro("previous", [](FbgMonitorStepper& m) { return Out1(m.st.previous, {fbg::kGratings}); },
                   nb::rv_policy::reference_internal)
      .def_prop_ro("seen",
                   [](FbgMonitorStepper& m) {
                     return nb::ndarray<nb::numpy, std::int64_t, nb::ndim<1>>(m.st.seen, {3});
                   },
                   nb::rv_policy::reference_internal)
      .def_prop_ro("repeats",
                   [](FbgMonitorStepper& m) {
                     return nb::ndarray<nb::numpy, std::int64_t, nb::ndim<1>>(m.st.repeats,
                                                                              {fbg::kGratings});
                   },
                   nb::rv_policy::reference_internal)
      .def_prop_ro("faulty",
                   [](FbgMonitorStepper& m) {
                     return nb::ndarray<nb::numpy, bool, nb::ndim<1>>(m.st.faulty, {fbg::kGratings});
                   },
                   nb::rv_policy::reference_internal)
      .def_prop_rw("has_previous", [](const FbgMonitorStepper& m) { return m.st.has_previous; },
                   [](FbgMonitorStepper& m, bool v) { m.st.has_previous = v; })
      .def_prop_rw("samples", [](const FbgMonitorStepper& m) { return m.st.samples; },
                   [](FbgMonitorStepper& m, std::int64_t v) { m.st.samples = v; })
      .def_prop_ro("faults", [](const FbgMonitorStepper& m) { return m.st.faults; },
                   "Faults the core's steps declared since the reset.")
      .def("fault",
           [](const FbgMonitorStepper& m, int i) {
             if (i < 0 || i >= m.st.faults) throw std::out_of_range("fault: no such index");
             return nb::make_tuple(m.st.fault_grating[i], m.st.fault_kind[i],
                                   m.st.fault_sample[i], m.st.fault_statistic[i]);
           },
           "i"_a, "The i-th declared fault: (grating, kind 0 dead / 1 stuck / 2 inconsistent, "
           "sample, statistic).");

  m.def("fbg_monitor_step",
        [](FbgMonitorStepper& m, const FbgEstimatorCore& c, const fbg::MonitorModel& mm,
           FbgOut<fbg::kEstimateValues> values, FbgFlags flags, VecIn<fbg::kGratings> x,
           VecIn<7> q, double sigma, double variance) -> std::int64_t {
          fbg::Estimate e;
          const fbg::MonitorStep r = fbg::monitor_step(*c.model, c.e, mm, m.s, m.st, x.data(),
                                                       Eigen::Map<const Vector7d>(q.data()),
                                                       sigma, variance, e);
          if (r == fbg::MonitorStep::QNotFinite) return -1;
          std::copy(e.values, e.values + fbg::kEstimateValues, values.data());
          bool* f = flags.data();
          f[0] = e.observable;
          std::copy(e.bad, e.bad + fbg::kGratings, f + 1);
          return r == fbg::MonitorStep::EvidenceRefused ? -2 : e.status;
        },
        "state"_a, "estimator"_a, "monitor"_a, "values"_a, "flags"_a, "shifts"_a, "q"_a,
        "sigma"_a, "variance"_a,
        "ForceMonitor's step of one sample: the estimate into values (23,) and flags (10,) as "
        "fbg_estimate's, the status returned; -1 (nothing done) unless q is finite; -2 when the "
        "evidence was refused after the time checks and the first estimate (in the buffers): "
        "the caller finishes the step.");
}
// ---- end of the FBG block ----------------------------------------------------------------------
}  // namespace

void bind_plant(nb::module_& m);  // cpp/src/plant_bindings.cpp
void bind_lens_batch(nb::module_& m);  // cpp/src/lens_batch_bindings.cpp
void bind_cooperative(nb::module_& m);  // cpp/src/cooperative_bindings.cpp

NB_MODULE(_core, m) {
  fast_array::init();
  m.doc() = "sheris C++ core: kinematics of SHER + I²RIS in the eye, the controller's QP data.";
  bind_model(m);
  bind_kinematics(m);
  bind_ik(m);
  bind_control(m);
  bind_sim(m);
  bind_fbg(m);
  bind_plant(m);
  bind_lens_batch(m);
  bind_cooperative(m);
}
