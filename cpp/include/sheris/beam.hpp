// The shaft as an Euler–Bernoulli beam (sheris.force.beam, the Python oracle): clamped at S0,
// loaded by the tip force at the tool tip and the sclera force on the shaft; the bending moment
// of a section is the same sum the FBG sensor model reads its gratings off, and the deflection
// integrates its curvature (M x z) / EI twice from the clamp (Simpson on each piece between
// load points: exact, the moment is affine there). Small deflections. SI units, base frame.
#pragma once

#include <Eigen/Dense>

namespace sheris::beam {

// The moment (N m) at the shaft point `section` of f_tip at `tip` and, when `loaded` (the
// section proximal of the contact), f_sclera at `contact`.
Eigen::Vector3d section_moment(const Eigen::Vector3d& section, const Eigen::Vector3d& tip,
                               const Eigen::Vector3d& f_tip, const Eigen::Vector3d& contact,
                               const Eigen::Vector3d& f_sclera, bool loaded);

struct Deflection {
  Eigen::Vector3d u = Eigen::Vector3d::Zero();      // lateral displacement (m)
  Eigen::Vector3d slope = Eigen::Vector3d::Zero();  // the axis's tilt (rad)
};

// At x m from the clamp `origin` along the unit `axis`, for flexural rigidity EI (N m^2),
// the tip force at `tip` and the sclera force at contact_x m from the clamp (it loads the
// sections proximal of it only).
Deflection deflection(double x, double EI, const Eigen::Vector3d& origin,
                      const Eigen::Vector3d& axis, const Eigen::Vector3d& tip,
                      const Eigen::Vector3d& f_tip, double contact_x,
                      const Eigen::Vector3d& f_sclera);

}  // namespace sheris::beam
