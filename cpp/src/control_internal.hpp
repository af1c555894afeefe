// Internals of the controller's QP data (control_points.cpp, control_rows.cpp, control_qp.cpp,
// control_ellipsoid.cpp).
#pragma once

#include <algorithm>
#include <cmath>

#include "sheris/control.hpp"

namespace sheris {
namespace control_detail {

using Eigen::Vector3d;

// Gradients divide by a distance; below this the direction is arbitrary anyway (never NaN).
constexpr double kTinyDistance = 1e-12;  // m
constexpr double kTinySquare = 1e-30;
constexpr double kPi = 3.14159265358979323846;
// The most snake points a workspace takes (the pruned lens search keeps its flags on the stack).
constexpr int kMaxSnakePoints = 128;
// A piece is left unsearched when its lower bound exceeds the nearest piece's distance by more
// than this (m): far above the rounding of the bound and of the distances (~1e-15 m).
constexpr double kPruneMargin = 1e-9;

// Link frames and point-velocity data at q, from the chain of kinematics.cpp (no allocation:
// tp's vectors are sized for the model).
void tool_points(const ControlModel& m, const Vector7d& q, ToolPoints& tp);

// Velocity Jacobian (3x7, base frame) of snake point i (0 the snake base ... the tip), and of
// the tool frame's origin S0; of tool_points(model, q).
Matrix3x7d snake_point_jacobian(const ControlModel& m, const ToolPoints& tp, int i);
Matrix3x7d tool_origin_jacobian(const ControlModel& m, const ToolPoints& tp);

// The tip's geometric Jacobian [v; w] (6x7), as jacobian() in kinematics.cpp.
Matrix6x7d tip_jacobian(const ControlModel& m, const ToolPoints& tp);

// Distances of every snake point to the retina (depth inside the sphere), the lens (signed
// distance to the ellipsoid, with its gradient in lens_normal) and the light pipe's axis
// segment. Without lens, the lens entries are left as they are.
void snake_distances(const ControlModel& m, const ToolPoints& tp,
                     std::vector<std::array<double, 3>>& dist,
                     std::vector<Vector3d>& lens_normal, bool lens = true);
// Gradient of snake point i's distance of a kind (0 retina, 1 lens, 2 light pipe).
Vector3d distance_gradient(const ControlModel& m, const Vector3d& p, int kind);

// The lens and light-pipe distance of every rigid piece of the snake (snake points k, k + 1),
// from the points' lens distances of snake_distances: exact minima over each segment.
void piece_distances(const ControlModel& m, const ToolPoints& tp,
                     const std::vector<std::array<double, 3>>& dist,
                     const std::vector<Vector3d>& lens_normal,
                     std::vector<std::array<PieceDistance, 2>>& pieces);

// As piece_distances (the light pipe's for every piece), but the lens's searched only where it
// can be the nearest piece's: a piece whose convexity lower bound (tangent planes of the lens
// distance at the points known so far) lies above the nearest known piece's distance is
// skipped, its entry holding that bound. The nearest piece (the first of equals, as a full
// search finds) and its two neighbours are exact; so are their points' entries in dist and
// lens_normal. base: snake point 0's lens distance. Returns the nearest piece.
int lens_pieces_pruned(const ControlModel& m, const ToolPoints& tp,
                       std::vector<std::array<double, 3>>& dist,
                       std::vector<Vector3d>& lens_normal,
                       std::vector<std::array<PieceDistance, 2>>& pieces,
                       const LensDistance& base);

// lens_distance with a start for its root (root: on entry a nearby point's root, <= 0 for
// none; on return this point's): the same distance to rounding, in fewer Newton steps.
LensDistance lens_distance_from(const ControlModel& m, const Vector3d& p, double& root);

// segment_lens_distance with the ends' lens distances already known (control_ellipsoid.cpp).
SegmentLensDistance segment_lens_distance(const ControlModel& m, const Vector3d& a,
                                          const Vector3d& b, const LensDistance& at_a,
                                          const LensDistance& at_b);

// The shaft inside the eye: the segment from its point nearest the trocar to the snake base,
// with its lens bound and light-pipe distance and where they are attained.
struct ShaftClearance {
  Vector3d a, b;                         // the segment (a == b before the snake base passes)
  double lens = 0;                       // smallest signed lens distance of the segment
  Vector3d lens_point, lens_gradient;    // its minimiser on the segment, the gradient there
  double pipe = 0;                       // segment-segment distance to the light pipe's axis
  Vector3d pipe_point, pipe_on_axis;     // the closest points
};
// at_base: the snake base's lens distance, if known.
ShaftClearance shaft_clearance(const ControlModel& m, const ToolPoints& tp, const Vector3d& e,
                               const Vector3d& rcm_offset = Vector3d::Zero(),
                               const LensDistance* at_base = nullptr);

// The clearances: retina at the snake points (a segment's deepest point inside a sphere is
// one of its ends), lens and light pipe over the snake's pieces and the shaft.
Clearances clearances_of(const ControlModel& m, const std::vector<std::array<double, 3>>& dist,
                         const std::vector<std::array<PieceDistance, 2>>& pieces,
                         const ShaftClearance& shaft, const Vector3d& e);

// The 18 rows A qd <= b (A, b in ws) and the clearances.
void constraint_rows(const ControlModel& m, const Vector3d& e, const Matrix3x7d& J_e,
                     ControlWorkspace& ws);

inline double clamp01(double x) { return std::min(1.0, std::max(0.0, x)); }

}  // namespace control_detail
}  // namespace sheris
