// The controller's inequality rows A qd <= b (docs/control.md, "The constraints and their gains").
//
// Distance rows are vector-field inequalities: for a clearance h >= h_safe,
// (-grad h . J) qd <= eta (h - h_safe). Row order: rcm (8), retina (tip, deepest other snake
// point), lens (shaft, nearest snake point and its two neighbours), light pipe (the same).
// Taking the nearest snake point and its neighbours keeps the QP's size fixed while the
// nearest point slides along the snake.
#include <cmath>

#include "control_internal.hpp"

namespace sheris {
namespace control_detail {

namespace {
// The first index of the smallest distance of a kind among snake points [0, end).
int argmin(const std::vector<std::array<double, 3>>& dist, int kind, int end) {
  int best = 0;
  for (int i = 1; i < end; ++i)
    if (dist[i][kind] < dist[best][kind]) best = i;
  return best;
}

// Snake point i and its two neighbours along the snake, kept within 0..last.
int neighbours_start(int i, int last) { return std::min(std::max(i - 1, 0), last - 2); }
}  // namespace

void constraint_rows(const ControlModel& m, const Vector3d& e, const Matrix3x7d& J_e,
                     ControlWorkspace& ws) {
  const ToolPoints& tp = ws.points;
  auto& A = ws.A;
  auto& b = ws.b;
  // RCM: e stays inside an octagon across the shaft (S0's x and y are across it).
  const Vector3d x0 = tp.R_base_tool.col(0), y0 = tp.R_base_tool.col(1);
  for (int k = 0; k < kRcmRows; ++k) {
    const double angle = k * (kPi / 4.0);
    const Vector3d n = std::cos(angle) * x0 + std::sin(angle) * y0;
    A.row(k) = n.transpose() * J_e;
    b[k] = m.eta[k] * (m.rcm_delta - n.dot(e));
  }

  snake_distances(m, tp, ws.dist);
  const ShaftClearance shaft = shaft_clearance(m, tp, e);
  ws.clearances = clearances_of(m, ws.dist, shaft, e);

  const int tip = m.snake_points - 1;
  const int lens0 = neighbours_start(argmin(ws.dist, 1, m.snake_points), tip);
  const int pipe0 = neighbours_start(argmin(ws.dist, 2, m.snake_points), tip);
  // (row, snake point, kind) of the snake-point rows
  struct Pick { int row, point, kind; };
  const Pick picks[8] = {{8, tip, 0},       {9, argmin(ws.dist, 0, tip), 0},
                         {11, lens0, 1},    {12, lens0 + 1, 1},
                         {13, lens0 + 2, 1}, {15, pipe0, 2},
                         {16, pipe0 + 1, 2}, {17, pipe0 + 2, 2}};
  for (const Pick& pk : picks) {
    const Vector3d grad = distance_gradient(m, tp.snake[pk.point], pk.kind);
    A.row(pk.row) = -(grad.transpose() * snake_point_jacobian(m, tp, pk.point));
    b[pk.row] = ws.dist[pk.point][pk.kind];
  }
  // The shaft's two points move rigidly: their velocity is the affine blend of S0's and S's.
  const Matrix3x7d J_tool = tool_origin_jacobian(m, tp);
  const Matrix3x7d J_base = snake_point_jacobian(m, tp, 0);
  const Vector3d axis = tp.snake[0] - tp.tool_origin;
  const Vector3d axis_scaled = axis / axis.squaredNorm();
  const Vector3d g_pipe = (shaft.pipe_point - shaft.pipe_on_axis) / std::max(shaft.pipe, kTinyDistance);
  const struct { int row; Vector3d point, grad; double dist; } shaft_rows[2] = {
      {10, shaft.lens_point, shaft.lens_gradient, shaft.lens},
      {14, shaft.pipe_point, g_pipe, shaft.pipe}};
  for (const auto& s : shaft_rows) {
    const double lam = (s.point - tp.tool_origin).dot(axis_scaled);
    A.row(s.row) = -((1.0 - lam) * (s.grad.transpose() * J_tool) + lam * (s.grad.transpose() * J_base));
    b[s.row] = s.dist;
  }
  for (int r = kRcmRows; r < kRows; ++r) b[r] = m.eta[r] * (b[r] - m.safe[r - kRcmRows]);
}

}  // namespace control_detail
}  // namespace sheris
