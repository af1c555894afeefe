// The controller's inequality rows A qd <= b (docs/control.md, "The constraints and their gains").
//
// Distance rows are vector-field inequalities: for a clearance h >= h_safe,
// (-grad h . J) qd <= eta (h - h_safe). Row order: rcm (8), retina (tip, deepest other snake
// point), lens (shaft, nearest snake piece and its two neighbours), light pipe (the same).
// A piece is the rigid segment between two consecutive snake points (the last: the last link
// and the tip); its distance is the minimum over the whole segment, and the row moves the
// point that attains it: on a rigid piece point velocities are affine along it, so that
// point's Jacobian is the blend (1 - s) J_k + s J_k+1 of its ends' (envelope theorem: the
// minimiser's slide along the piece does not count). The retina needs only points (a
// segment's deepest point inside a sphere is one of its ends). Taking the nearest piece and
// its neighbours keeps the QP's size fixed while the nearest piece changes along the snake.
// The lens and light-pipe safe distances include keepout_tightening (ControlModel::safe).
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

// The first index of the smallest distance of a kind (0 lens, 1 light pipe) among the pieces.
int argmin(const std::vector<std::array<PieceDistance, 2>>& pieces, int kind) {
  int best = 0;
  for (int k = 1; k < static_cast<int>(pieces.size()); ++k)
    if (pieces[k][kind].distance < pieces[best][kind].distance) best = k;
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

  // The lens distances only where they can matter: the nearest piece and the rows' (the same
  // rows and clearances as the full search, without ~25 segment searches per cycle).
  snake_distances(m, tp, ws.dist, ws.lens_normal, false);
  const LensDistance base = lens_distance(m, tp.snake[0]);
  lens_pieces_pruned(m, tp, ws.dist, ws.lens_normal, ws.pieces, base);
  const ShaftClearance shaft = shaft_clearance(m, tp, e, ws.rcm_offset, &base);
  ws.clearances = clearances_of(m, ws.dist, ws.pieces, shaft, e);

  const int tip = m.snake_points - 1;
  for (const int row : {8, 9}) {  // retina: the tip, the deepest other snake point
    const int i = row == 8 ? tip : argmin(ws.dist, 0, tip);
    const Vector3d grad = distance_gradient(m, tp.snake[i], 0);
    A.row(row) = -(grad.transpose() * snake_point_jacobian(m, tp, i));
    b[row] = ws.dist[i][0];
  }
  const int last_piece = m.snake_points - 2;
  for (int kind = 0; kind < 2; ++kind) {  // lens rows 11-13, light-pipe rows 15-17
    const int first = neighbours_start(argmin(ws.pieces, kind), last_piece);
    for (int j = 0; j < 3; ++j) {
      const int k = first + j, row = (kind == 0 ? 11 : 15) + j;
      const PieceDistance& pd = ws.pieces[k][kind];
      const Vector3d& grad = pd.gradient;
      A.row(row) = -((1.0 - pd.s) * (grad.transpose() * snake_point_jacobian(m, tp, k)) +
                     pd.s * (grad.transpose() * snake_point_jacobian(m, tp, k + 1)));
      b[row] = pd.distance;
    }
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
