// The shaft beam (sheris/beam.hpp): sheris.force.beam's arithmetic.
// CMakeLists.txt compiles this file with -ffp-contract=off (not GCC's `#pragma GCC optimize`,
// which also stopped the inlining of every function after it, Eigen's included).
#if defined(__clang__)
#pragma clang fp contract(off)
#endif
#include "sheris/beam.hpp"

namespace sheris::beam {

using Eigen::Vector3d;

Vector3d section_moment(const Vector3d& section, const Vector3d& tip, const Vector3d& f_tip,
                        const Vector3d& contact, const Vector3d& f_sclera, bool loaded) {
  Vector3d m = (tip - section).cross(f_tip);
  if (loaded) m += (contact - section).cross(f_sclera);
  return m;
}

Deflection deflection(double x, double EI, const Vector3d& origin, const Vector3d& axis,
                      const Vector3d& tip, const Vector3d& f_tip, double contact_x,
                      const Vector3d& f_sclera) {
  const Vector3d contact = origin + contact_x * axis;
  auto kappa = [&](double s) {  // continuous at a point load (the shear jumps)
    return Vector3d(section_moment(origin + s * axis, tip, f_tip, contact, f_sclera,
                                   s < contact_x).cross(axis) / EI);
  };
  Deflection d;
  double knots[3] = {0.0, x, x};
  int n = 1;
  if (0.0 < contact_x && contact_x < x) knots[1] = contact_x, n = 2;
  for (int i = 0; i < n; ++i) {
    const double a = knots[i], b = knots[i + 1], mid = 0.5 * (a + b), h = b - a;
    const Vector3d ka = kappa(a), km = kappa(mid), kb = kappa(b);
    d.slope += h / 6.0 * (ka + 4.0 * km + kb);
    d.u += h / 6.0 * ((x - a) * ka + 4.0 * (x - mid) * km + (x - b) * kb);
  }
  return d;
}

}  // namespace sheris::beam
