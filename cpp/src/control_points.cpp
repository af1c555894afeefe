// Points along the tool, their velocity Jacobians and the distances of the tool's points and
// rigid pieces (the segments between consecutive snake points) to the eye's keep-outs.
//
// Snake point i: 0 the snake base S, then each virtual joint's rotation point, the last the
// tip (the origins of link frames 6... of forward_frames). A point's velocity Jacobian is the
// sum of the twists of the joints before it; the snake's columns use prefix sums of the
// virtual joints' axes, W = sum w_k and M = sum w_k x o_k, as jacobian() does for the tip:
// column = ratio (W x p - M). Exact, and O(1) per point.
#include <limits>
#include <stdexcept>

#include "chain.hpp"
#include "control_internal.hpp"

namespace sheris {
namespace control_detail {

using Eigen::Matrix3d;

void tool_points(const ControlModel& m, const Vector7d& q, ToolPoints& tp) {
  detail::SherChain chain;
  detail::sher_chain(m.kin, q, chain);
  const Eigen::Isometry3d& tilt = chain.frame[kSherJoints - 1];
  const Eigen::Isometry3d S0 = tilt * m.kin.mount;  // as forward_frames: frame 5
  const Eigen::Isometry3d S = detail::snake_base_from_tilt(m.kin, tilt);
  tp.R_base_tool = S0.linear();
  tp.tool_origin = S0.translation();
  for (int j = 0; j < kSherJoints; ++j) {
    tp.axis[j] = chain.axis[j];
    tp.axis_point[j] = chain.frame[j].translation();
  }
  tp.shaft_axis = S.linear().col(2);
  Matrix3d R = S.linear();
  Vector3d p = S.translation();
  Vector3d W[2] = {Vector3d::Zero(), Vector3d::Zero()};
  Vector3d M[2] = {Vector3d::Zero(), Vector3d::Zero()};
  tp.snake[0] = p;
  tp.W[0] = {W[0], W[1]};
  tp.M[0] = {M[0], M[1]};
  int i = 0;
  detail::walk_snake(m.kin, q[5], q[6], R, p,
                     [&](int kind, const Matrix3d& Rj, const Vector3d& pj) {
                       const Vector3d w = Rj.col(kind == 0 ? 1 : 0);
                       W[kind] += w;
                       M[kind] += w.cross(pj);
                       ++i;
                       tp.snake[i] = pj;
                       tp.W[i] = {W[0], W[1]};
                       tp.M[i] = {M[0], M[1]};
                     });
  ++i;
  tp.snake[i] = p;
  tp.W[i] = {W[0], W[1]};
  tp.M[i] = {M[0], M[1]};
  tp.R_base_tip = R;
}

namespace {
// SHER's columns at point p: a stage moves it along its axis, a revolute joint about its axis.
void sher_columns(const ControlModel& m, const ToolPoints& tp, const Vector3d& p, Matrix3x7d& J) {
  for (int j = 0; j < kSherJoints; ++j) {
    const Vector3d& a = tp.axis[j];
    if (m.kin.type[j] == JointType::Prismatic)
      J.col(j) = a;
    else
      J.col(j) = a.cross(p - tp.axis_point[j]);
  }
}
}  // namespace

Matrix3x7d snake_point_jacobian(const ControlModel& m, const ToolPoints& tp, int i) {
  Matrix3x7d J;
  const Vector3d& p = tp.snake[i];
  sher_columns(m, tp, p, J);
  const double r = m.kin.virtual_ratio();
  for (int kind = 0; kind < 2; ++kind)
    J.col(5 + kind) = r * (tp.W[i][kind].cross(p) - tp.M[i][kind]);
  return J;
}

Matrix3x7d tool_origin_jacobian(const ControlModel& m, const ToolPoints& tp) {
  Matrix3x7d J;
  sher_columns(m, tp, tp.tool_origin, J);
  J.col(5).setZero();
  J.col(6).setZero();
  return J;
}

Matrix6x7d tip_jacobian(const ControlModel& m, const ToolPoints& tp) {
  const int tip = m.snake_points - 1;
  Matrix6x7d J;
  J.topRows<3>() = snake_point_jacobian(m, tp, tip);
  for (int j = 0; j < kSherJoints; ++j)
    J.block<3, 1>(3, j) = m.kin.type[j] == JointType::Prismatic ? Vector3d::Zero() : tp.axis[j];
  const double r = m.kin.virtual_ratio();
  for (int kind = 0; kind < 2; ++kind) J.block<3, 1>(3, 5 + kind) = r * tp.W[tip][kind];
  return J;
}

void snake_distances(const ControlModel& m, const ToolPoints& tp,
                     std::vector<std::array<double, 3>>& dist,
                     std::vector<Vector3d>& lens_normal, bool lens) {
  const ControlParams& c = m.p;
  for (int i = 0; i < m.snake_points; ++i) {
    const Vector3d& p = tp.snake[i];
    dist[i][0] = c.eye_radius - (p - c.eye_centre).norm();
    if (lens) {
      const LensDistance d = lens_distance(m, p);
      dist[i][1] = d.distance;
      lens_normal[i] = d.normal;
    }
    Vector3d rel = p - c.pipe_trocar;
    rel -= clamp01(rel.dot(m.pipe_d_over_len2)) * m.pipe_d;
    dist[i][2] = rel.norm();
  }
}

Vector3d distance_gradient(const ControlModel& m, const Vector3d& p, int kind) {
  const ControlParams& c = m.p;
  if (kind == 0) {  // toward the eye's centre
    const Vector3d rel = p - c.eye_centre;
    return rel * (-1.0 / std::max(rel.norm(), kTinyDistance));
  }
  if (kind == 1) return lens_distance(m, p).normal;  // the outward normal at the closest point
  Vector3d rel = p - c.pipe_trocar;  // away from the light pipe's axis
  rel -= clamp01(rel.dot(m.pipe_d_over_len2)) * m.pipe_d;
  return rel / std::max(rel.norm(), kTinyDistance);
}

namespace {
// Closest points of the segments [p0, p1] and [q0, q1] (Ericson, Real-Time Collision
// Detection, 5.1.9); returns the distance.
double segment_segment(const Vector3d& p0, const Vector3d& p1, const Vector3d& q0,
                       const Vector3d& q1, Vector3d& cp, Vector3d& cq, double* s_out = nullptr) {
  const Vector3d d1 = p1 - p0, d2 = q1 - q0, r = p0 - q0;
  const double a = d1.squaredNorm(), e = d2.squaredNorm(), f = d2.dot(r);
  double s = 0, t = 0;
  if (a <= kTinySquare && e <= kTinySquare) {
    s = t = 0;
  } else if (a <= kTinySquare) {
    t = clamp01(f / e);
  } else {
    const double cc = d1.dot(r);
    if (e <= kTinySquare) {
      s = clamp01(-cc / a);
    } else {
      const double b = d1.dot(d2), denom = a * e - b * b;
      s = denom > kTinySquare ? clamp01((b * f - cc * e) / denom) : 0.0;
      t = (b * s + f) / e;
      if (t < 0) {
        t = 0;
        s = clamp01(-cc / a);
      } else if (t > 1) {
        t = 1;
        s = clamp01((b - cc) / a);
      }
    }
  }
  cp = p0 + s * d1;
  cq = q0 + t * d2;
  if (s_out) *s_out = s;
  return (cp - cq).norm();
}
}  // namespace

namespace {
void lens_piece(const ControlModel& m, const ToolPoints& tp, int k,
                const std::vector<std::array<double, 3>>& dist,
                const std::vector<Vector3d>& lens_normal, PieceDistance& lens) {
  const SegmentLensDistance seg = segment_lens_distance(
      m, tp.snake[k], tp.snake[k + 1], LensDistance{dist[k][1], lens_normal[k]},
      LensDistance{dist[k + 1][1], lens_normal[k + 1]});
  lens.distance = seg.d.distance;
  lens.s = seg.t;
  lens.point = seg.point;
  lens.gradient = seg.d.normal;
}

void pipe_pieces(const ControlModel& m, const ToolPoints& tp,
                 std::vector<std::array<PieceDistance, 2>>& pieces) {
  const ControlParams& c = m.p;
  for (int k = 0; k + 1 < m.snake_points; ++k) {
    PieceDistance& pipe = pieces[k][1];
    Vector3d on_axis;
    pipe.distance = segment_segment(tp.snake[k], tp.snake[k + 1], c.pipe_trocar, c.pipe_tip,
                                    pipe.point, on_axis, &pipe.s);
    // away from the light pipe's axis (envelope theorem: the closest points' slide along the
    // two segments does not count)
    pipe.gradient = (pipe.point - on_axis) / std::max(pipe.distance, kTinyDistance);
  }
}
}  // namespace

void piece_distances(const ControlModel& m, const ToolPoints& tp,
                     const std::vector<std::array<double, 3>>& dist,
                     const std::vector<Vector3d>& lens_normal,
                     std::vector<std::array<PieceDistance, 2>>& pieces) {
  for (int k = 0; k + 1 < m.snake_points; ++k)
    lens_piece(m, tp, k, dist, lens_normal, pieces[k][0]);
  pipe_pieces(m, tp, pieces);
}

int lens_pieces_pruned(const ControlModel& m, const ToolPoints& tp,
                       std::vector<std::array<double, 3>>& dist,
                       std::vector<Vector3d>& lens_normal,
                       std::vector<std::array<PieceDistance, 2>>& pieces,
                       const LensDistance& base) {
  const int P = m.snake_points - 1;
  // the snake has at most a few dozen points (kMaxSnakePoints, checked in ControlWorkspace)
  std::array<bool, kMaxSnakePoints> point_known{}, piece_known{};
  std::array<int, kMaxSnakePoints> planes;
  int n_planes = 0;
  auto know = [&](int i) {
    if (point_known[i]) return;
    const LensDistance d = i == 0 ? base : lens_distance(m, tp.snake[i]);
    dist[i][1] = d.distance;
    lens_normal[i] = d.normal;
    point_known[i] = true;
    planes[n_planes++] = i;
  };
  auto exact = [&](int k) {
    if (piece_known[k]) return;
    know(k);
    know(k + 1);
    lens_piece(m, tp, k, dist, lens_normal, pieces[k][0]);
    piece_known[k] = true;
  };
  // The signed distance to a convex body is convex: at a known point s it is bounded below by
  // its tangent plane, d_s + n_s . (p - s), and over a piece by the smaller of that bound at
  // its two ends (the bound is linear along it). A piece's bound is the largest over the
  // planes known so far: each plane is taken into it once (max is exact: in any order, the
  // same number).
  std::array<double, kMaxSnakePoints> lower;
  lower.fill(-std::numeric_limits<double>::infinity());
  std::array<int, kMaxSnakePoints> planes_in{};  // the planes taken into lower[k]
  auto bound = [&](int k) {
    double lb = lower[k];
    for (int j = planes_in[k]; j < n_planes; ++j) {
      const int s = planes[j];
      const Vector3d& n = lens_normal[s];
      const double at_a = dist[s][1] + n.dot(tp.snake[k] - tp.snake[s]);
      const double at_b = dist[s][1] + n.dot(tp.snake[k + 1] - tp.snake[s]);
      lb = std::max(lb, std::min(at_a, at_b));
    }
    planes_in[k] = n_planes;
    return lower[k] = lb;
  };
  know(0);
  int best = -1;
  for (;;) {
    int next = -1;
    double next_lb = 0.0;
    for (int k = 0; k < P; ++k) {
      if (piece_known[k]) continue;
      const double lb = bound(k);
      pieces[k][0].distance = lb;  // a lower bound until the piece is known
      if (next < 0 || lb < next_lb) next = k, next_lb = lb;
    }
    if (next < 0 || (best >= 0 && next_lb > pieces[best][0].distance + kPruneMargin)) break;
    exact(next);
    const double d = pieces[next][0].distance;
    if (best < 0 || d < pieces[best][0].distance || (d == pieces[best][0].distance && next < best))
      best = next;
  }
  // the rows' pieces: the nearest and its two neighbours, within 0..P - 1 (as constraint_rows)
  const int first = std::min(std::max(best - 1, 0), P - 3);
  for (int k = first; k < first + 3; ++k) exact(k);
  pipe_pieces(m, tp, pieces);
  return best;
}

ShaftClearance shaft_clearance(const ControlModel& m, const ToolPoints& tp, const Vector3d& e,
                               const Vector3d& rcm_offset, const LensDistance* at_base) {
  const ControlParams& c = m.p;
  ShaftClearance sh;
  sh.b = tp.snake[0];
  sh.a = m.kin.trocar + rcm_offset + e;  // the shaft line's point nearest the pivot
  if (tp.R_base_tool.col(2).dot(sh.b - sh.a) <= 0.0) sh.a = sh.b;
  const SegmentLensDistance lens =
      at_base == nullptr ? segment_lens_distance(m, sh.a, sh.b)
                         : segment_lens_distance(m, sh.a, sh.b, lens_distance(m, sh.a), *at_base);
  sh.lens = lens.d.distance;
  sh.lens_point = lens.point;
  sh.lens_gradient = lens.d.normal;
  sh.pipe = segment_segment(sh.a, sh.b, c.pipe_trocar, c.pipe_tip, sh.pipe_point, sh.pipe_on_axis);
  return sh;
}

Clearances clearances_of(const ControlModel& m, const std::vector<std::array<double, 3>>& dist,
                         const std::vector<std::array<PieceDistance, 2>>& pieces,
                         const ShaftClearance& shaft, const Vector3d& e) {
  std::array<double, 3> lo = dist[0];
  for (int i = 1; i < m.snake_points; ++i) lo[0] = std::min(lo[0], dist[i][0]);
  for (int k = 0; k + 1 < m.snake_points; ++k)
    for (int kind = 1; kind < 3; ++kind) lo[kind] = std::min(lo[kind], pieces[k][kind - 1].distance);
  const ControlParams& c = m.p;
  Clearances out;
  out.rcm_error = e.norm();
  out.retina = lo[0];
  out.lens = std::min(lo[1] - c.snake_radius, shaft.lens - c.shaft_radius);
  out.light_pipe = std::min(lo[2] - c.snake_radius, shaft.pipe - c.shaft_radius) - c.pipe_radius;
  return out;
}

}  // namespace control_detail

namespace {
// The tool frame and the snake points of link frames (as forward_frames), for recorded states.
ToolPoints points_from_frames(const ControlModel& m, const Eigen::Isometry3d* frames,
                              int frame_count) {
  if (frame_count != m.kin.frame_count()) throw std::invalid_argument("frames");
  constexpr int kTool = kSherJoints, kSnakeBase = kSherJoints + 1;
  ToolPoints tp;
  tp.R_base_tool = frames[kTool].linear();
  tp.tool_origin = frames[kTool].translation();
  tp.snake.resize(m.snake_points);
  for (int i = 0; i < m.snake_points; ++i) tp.snake[i] = frames[kSnakeBase + i].translation();
  return tp;
}
}  // namespace

Clearances clearances_from_frames(const ControlModel& m, const Eigen::Isometry3d* frames,
                                  int frame_count, const Eigen::Vector3d& e) {
  using namespace control_detail;
  const ToolPoints tp = points_from_frames(m, frames, frame_count);
  std::vector<std::array<double, 3>> dist(m.snake_points);
  std::vector<Vector3d> lens_normal(m.snake_points);
  std::vector<std::array<PieceDistance, 2>> pieces(m.snake_points - 1);
  snake_distances(m, tp, dist, lens_normal);
  piece_distances(m, tp, dist, lens_normal, pieces);
  return clearances_of(m, dist, pieces, shaft_clearance(m, tp, e), e);
}

void piece_distances_from_frames(const ControlModel& m, const Eigen::Isometry3d* frames,
                                 int frame_count, std::vector<std::array<PieceDistance, 2>>& pieces) {
  using namespace control_detail;
  const ToolPoints tp = points_from_frames(m, frames, frame_count);
  std::vector<std::array<double, 3>> dist(m.snake_points);
  std::vector<Vector3d> lens_normal(m.snake_points);
  pieces.resize(m.snake_points - 1);
  snake_distances(m, tp, dist, lens_normal);
  piece_distances(m, tp, dist, lens_normal, pieces);
}

}  // namespace sheris
