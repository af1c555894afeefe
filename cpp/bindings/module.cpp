// nanobind bindings of the sheris C++ core (module sheris._core).
//
// Inputs are validated in Python (sheris.kinematics); these functions assume finite inputs of
// the right shape and check only the shapes. Batched calls release the GIL.
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/vector.h>

#include <stdexcept>

#include "sheris/kinematics.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using namespace sheris;

namespace {

using Matrix4dRow = Eigen::Matrix<double, 4, 4, Eigen::RowMajor>;
template <int Cols>
using BatchIn = nb::ndarray<const double, nb::numpy, nb::shape<-1, Cols>, nb::c_contig, nb::device::cpu>;

Matrix4dRow to_matrix(const Eigen::Isometry3d& T) { return T.matrix(); }

template <class T>
nb::ndarray<nb::numpy, double> owned_array(T* data, std::initializer_list<size_t> shape) {
  nb::capsule owner(data, [](void* p) noexcept { delete[] static_cast<T*>(p); });
  return nb::ndarray<nb::numpy, double>(data, shape, owner);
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

}  // namespace

NB_MODULE(_core, m) {
  m.doc() = "sheris C++ core: kinematics of SHER + I²RIS in the eye.";
  bind_model(m);
  bind_kinematics(m);
}
