// nanobind binding of the evaluation's lens measure over whole recordings, registered from
// cpp/bindings/module.cpp (bind_lens_batch): per sample, the smallest signed lens distance of a
// set of rigid parts (segments with radii), with the controller's segment distance
// (control_ellipsoid.cpp). The numpy implementation (sheris.control.geometry) stays the test
// oracle; a report's recordings hold ~10^5 such segments, which numpy took seconds over.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "sheris/control.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using Parts = nb::ndarray<const double, nb::numpy, nb::shape<-1, -1, 3>, nb::c_contig, nb::device::cpu>;
using Radii = nb::ndarray<const double, nb::numpy, nb::shape<-1>, nb::c_contig, nb::device::cpu>;

// Distance from the origin to the segment [p, q].
double nearest(const Eigen::Vector3d& p, const Eigen::Vector3d& q) {
  const Eigen::Vector3d d = q - p;
  const double dd = d.squaredNorm();
  const double t = dd > 0.0 ? std::clamp(-p.dot(d) / dd, 0.0, 1.0) : 0.0;
  return (p + t * d).norm();
}

// A lower bound of the smallest signed lens distance over [a, b] (as sheris.evaluation.metrics
// _lens_bounds): the lens lies inside its outer sphere, and its level sets are homothetic, so
// with rho the smallest level |y / axes| on the segment, (rho - 1) a_min outside, (rho - 1)
// a_max inside.
double lower_bound(const sheris::ControlModel& m, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const Eigen::Vector3d& axes = m.p.lens_semi_axes;
  const Eigen::Vector3d ya = a - m.p.lens_centre, yb = b - m.p.lens_centre;
  const double rho = nearest(ya.cwiseQuotient(axes), yb.cwiseQuotient(axes));
  const double level = (rho - 1.0) * (rho >= 1.0 ? axes.minCoeff() : axes.maxCoeff());
  return std::max(nearest(ya, yb) - axes.maxCoeff(), level);
}

double exact(const sheris::ControlModel& m, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  if ((b - a).squaredNorm() <= 1e-30) return sheris::lens_distance(m, a).distance;  // a point
  return sheris::segment_lens_distance(m, a, b).d.distance;
}

nb::ndarray<nb::numpy, double> min_part_lens_clearance(const sheris::ControlModel& model,
                                                       const Parts& a, const Parts& b,
                                                       const Radii& radii) {
  const size_t n = a.shape(0), parts = a.shape(1);
  if (b.shape(0) != n || b.shape(1) != parts || radii.shape(0) != parts)
    throw std::invalid_argument("a, b, radii: expected (N, P, 3), (N, P, 3) and (P,) (got b (" +
                                std::to_string(b.shape(0)) + ", " + std::to_string(b.shape(1)) +
                                ", 3), radii (" + std::to_string(radii.shape(0)) + ",))");
  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  constexpr double kSlack = 1e-9;  // the bound's rounding against the exact distance's
  double* out = new double[n];
  {
    nb::gil_scoped_release release;
    std::vector<std::pair<double, size_t>> order(parts);
    for (size_t k = 0; k < n; ++k) {
      const double* pa = a.data() + 3 * k * parts;
      const double* pb = b.data() + 3 * k * parts;
      bool finite = true;
      for (size_t j = 0; j < parts; ++j) {
        const Eigen::Map<const Eigen::Vector3d> ea(pa + 3 * j), eb(pb + 3 * j);
        finite = finite && ea.allFinite() && eb.allFinite();
        order[j] = {finite ? lower_bound(model, ea, eb) - radii.data()[j] : 0.0, j};
      }
      if (!finite) {
        out[k] = kNaN;
        continue;
      }
      // exact distances in the order of the lower bounds, until the next bound cannot beat the
      // best so far (usually after one or two of the parts)
      std::sort(order.begin(), order.end());
      double best = std::numeric_limits<double>::infinity();
      for (const auto& [bound, j] : order) {
        if (bound > best + kSlack) break;
        best = std::min(best, exact(model, Eigen::Map<const Eigen::Vector3d>(pa + 3 * j),
                                    Eigen::Map<const Eigen::Vector3d>(pb + 3 * j)) -
                                  radii.data()[j]);
      }
      out[k] = best;
    }
  }
  nb::capsule owner(out, [](void* p) noexcept { delete[] static_cast<double*>(p); });
  return nb::ndarray<nb::numpy, double>(out, {n}, owner);
}

}  // namespace

void bind_lens_batch(nb::module_& m) {
  m.def("min_part_lens_clearance", &min_part_lens_clearance, "model"_a, "a"_a, "b"_a, "radii"_a,
        "Per sample (N,), the smallest signed lens distance (m, negative inside) minus the part's "
        "radius over P rigid parts, segments [a, b] (N, P, 3, base frame) of radii (P,) (m); NaN "
        "where a part has a non-finite end.");
}
