// The constrained velocity controller's QP data, built in one pass per control cycle
// (docs/control.md, "The QP"; the Python side: sheris.control).
//
//   minimise   1/2 x'Hx + g'x     x = (qd / v, s): joint speeds as fractions of the box's speed
//   subject to C x <= u,  lower <= x <= upper       limits v, and one slack per constraint group
//
// ControlModel is immutable (built once from the kinematic model and the controller's
// configuration); ControlWorkspace is the mutable per-controller scratch and output. Nothing
// allocates per cycle. Rows, in order: rcm (8), retina (2), lens (4), light_pipe (4).
#pragma once

#include <array>
#include <vector>

#include "sheris/model.hpp"

namespace sheris {

constexpr int kGroups = 4;                  // rcm, retina, lens, light_pipe
constexpr int kRcmRows = 8;                 // an octagon across the shaft
constexpr std::array<int, kGroups> kGroupRows = {kRcmRows, 2, 4, 4};
constexpr int kRows = kRcmRows + 2 + 4 + 4;  // 18
constexpr int kQPVars = kJoints + kGroups;  // 11

// Everything besides the kinematics, SI units, gains in 1/s (names as in ControllerConfig and
// EyeGeometry). Validated in Python; ControlModel's constructor re-checks signs and finiteness.
struct ControlParams {
  // the eye's keep-outs, base frame
  Eigen::Vector3d eye_centre = Eigen::Vector3d::Zero();
  double eye_radius = 0, retina_margin = 0;
  Eigen::Vector3d lens_centre = Eigen::Vector3d::Zero();
  Eigen::Vector3d lens_semi_axes = Eigen::Vector3d::Ones();
  Eigen::Vector3d pipe_trocar = Eigen::Vector3d::Zero(), pipe_tip = Eigen::Vector3d::UnitZ();
  double pipe_radius = 0;
  double shaft_radius = 0, snake_radius = 0;
  // the configuration
  bool position_task = false;
  double timestep = 1e-3, position_gain = 0, direction_gain = 0, max_tip_speed = 0,
         max_tip_angular_speed = 0, direction_length = 0, damping = 0, posture_weight = 0,
         posture_gain = 0, rcm_weight = 0, rcm_gain = 0, rcm_tolerance = 0, rcm_eta = 0,
         retina_eta = 0, lens_eta = 0, light_pipe_eta = 0, lens_clearance = 0,
         light_pipe_clearance = 0, joint_margin = 0, joint_eta = 0, speed_fraction = 1,
         slack_weight = 0;
  // m: added to the lens and light-pipe rows' safe distances, so that the rows' first-order
  // prediction error (its steady-state bias, error / (eta dt)) stays on the safe side
  double keepout_tightening = 0;
  double reference_speed = 1e-3;  // m/s: the QP's residuals are divided by it
  double relaxed_slack = 1e-6;    // slack (reference speeds) above which a group is relaxed
};

struct ControlModel {
  ControlModel(const Model& kinematics, const ControlParams& params);  // throws invalid_argument

  Model kin;
  ControlParams p;
  // derived
  int snake_points;                    // snake base, 2 per rolling joint, tip
  Vector7d speed, inv_speed;           // the box's speeds (speed_fraction * velocity limits)
  Vector7d lower_soft, upper_soft;     // the limits moved inward by joint_margin of each range
  Vector7d column_scale;               // speed / reference_speed
  double rcm_delta;                    // the octagon's inradius
  std::array<double, kRows> eta;       // per row
  std::array<double, kRows - kRcmRows> safe;  // safe distance of each distance row, radii in
  Eigen::Vector3d lens_shift;          // a_i^2 - a_min^2 (the closest-point root's shift)
  double lens_a2_min;                  // a_min^2
  Eigen::Vector3d pipe_d, pipe_d_over_len2;
  double rcm_root, rcm_target;         // sqrt(w_rcm), -k_rcm sqrt(w_rcm)
};

// A tip target in the eye frame (m, m/s, rad/s); direction unit, or absent.
struct ControlTarget {
  Eigen::Vector3d position_in_eye, velocity_in_eye, angular_velocity_in_eye, direction_in_eye;
  bool has_direction = false;
};

// Distances to each boundary (m): as sheris.control.Clearances.
struct Clearances {
  double rcm_error = 0, retina = 0, lens = 0, light_pipe = 0;
};

// The tool's points in the base frame: the tool frame S0 and the snake's axis points (the
// snake base S, each virtual joint's rotation point, the tip), with what their velocity
// Jacobians need (prefix sums of the snake's joint axes, as in jacobian()).
struct ToolPoints {
  Eigen::Matrix3d R_base_tool;    // S0's orientation: column 2 the shaft direction
  Eigen::Vector3d tool_origin;    // S0
  std::vector<Eigen::Vector3d> snake;
  // velocity Jacobian data (filled by tool_points(model, q) only)
  std::array<Eigen::Vector3d, kSherJoints> axis, axis_point;
  Eigen::Vector3d shaft_axis;  // the snake base frame's z axis (tool_points only)
  std::vector<std::array<Eigen::Vector3d, 2>> W, M;  // per snake point: sum w, sum w x o
  Eigen::Matrix3d R_base_tip;
};

// A rigid piece of the snake (the segment between snake points k and k + 1; the last one the
// last link with the tip) against a keep-out: the smallest distance of its axis to it (m; the
// lens's signed, the light pipe's axis segment's), where it is attained (s in [0, 1] along the
// piece, the point) and the distance's gradient with respect to that point of the piece.
struct PieceDistance {
  double distance = 0, s = 0;
  Eigen::Vector3d point = Eigen::Vector3d::Zero(), gradient = Eigen::Vector3d::UnitZ();
};

// Per-cycle QP data and results (mutable; one per controller). Row-major so that numpy sees C
// arrays.
struct ControlWorkspace {
  explicit ControlWorkspace(const ControlModel& model);

  const ControlModel* model;  // the model it was sized for (must outlive it)
  Eigen::Matrix<double, kQPVars, kQPVars, Eigen::RowMajor> H;
  Eigen::Matrix<double, kQPVars, 1> g;
  Eigen::Matrix<double, kRows, kQPVars, Eigen::RowMajor> C;
  // The bounds in DAQP's layout, so that the solver reads them in place: the simple bounds on
  // x (kQPVars: lower <= x <= upper), then the rows (kRows: C x <= u; lower bound -1e20, none).
  Eigen::Matrix<double, kQPVars + kRows, 1> bounds_upper, bounds_lower;
  auto lower() { return bounds_lower.head<kQPVars>(); }
  auto upper() { return bounds_upper.head<kQPVars>(); }
  auto u() { return bounds_upper.tail<kRows>(); }
  Eigen::Matrix<double, kRows, kJoints, Eigen::RowMajor> A;  // rows in joint speeds: A qd <= b
  Eigen::Matrix<double, kRows, 1> b;
  Clearances clearances;
  // Where the RCM rows and the drive-back hold the shaft: the trocar plus this offset (m, base
  // frame; zero by default). Set per cycle by a mode that moves the pivot (the cooperative
  // mode's sclera-force term follows the port of an eye that turns).
  Eigen::Vector3d rcm_offset = Eigen::Vector3d::Zero();
  double position_error = 0;   // m
  double direction_error = 0;  // rad, 0 without a target direction
  ToolPoints points;
  std::vector<std::array<double, 3>> dist;  // per snake point: retina, lens, light pipe
  std::vector<Eigen::Vector3d> lens_normal;  // per snake point: the lens distance's gradient
  std::vector<std::array<PieceDistance, 2>> pieces;  // per snake piece: lens, light pipe
};

// Builds H, g, C, u, lower, upper (and A, b, the clearances and the tracking errors) at q for
// the target. Anything but Ok (workspace contents then unspecified): the caller must not solve.
enum class QPStatus : int { Ok = 0, QNotFinite = 1, TargetNotFinite = 2, DataNotFinite = 3 };
QPStatus control_qp(const ControlModel& model, const Vector7d& q, const ControlTarget& target,
                ControlWorkspace& ws);

// The joint speed box at q (m/s, rad/s): speed limits tightened near the position limits by a
// vector-field inequality; where q is past a margin it demands a recovery. Never empty.
void velocity_bounds(const ControlModel& model, const Vector7d& q, Vector7d& lo, Vector7d& hi);

// The tool points and the clearances from given link frames (as forward_frames) and the RCM
// error vector e: for checking recorded states.
Clearances clearances_from_frames(const ControlModel& model, const Eigen::Isometry3d* frames,
                                  int frame_count, const Eigen::Vector3d& e);

// Per snake piece k (snake points k, k + 1) of the link frames (as forward_frames): the lens
// and light-pipe PieceDistance (control_points.cpp); pieces has snake_points - 1 entries.
void piece_distances_from_frames(const ControlModel& model, const Eigen::Isometry3d* frames,
                                 int frame_count, std::vector<std::array<PieceDistance, 2>>& pieces);

// The signed distance of point p to the lens ellipsoid (m; negative inside) and its gradient,
// the outward unit normal at the closest surface point (control_ellipsoid.cpp).
// For a point exactly on the medial disc (inside, equidistant to two surface points) one of
// them is taken.
struct LensDistance {
  double distance = 0;
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();
};
LensDistance lens_distance(const ControlModel& m, const Eigen::Vector3d& p);

// The segment [a, b]'s smallest signed lens distance: its parameter t, point and distance.
struct SegmentLensDistance {
  double t = 0;
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
  LensDistance d;
};
SegmentLensDistance segment_lens_distance(const ControlModel& m, const Eigen::Vector3d& a,
                                          const Eigen::Vector3d& b);

// The command from a QP solution x (kQPVars): qd = x_joints * speed, the slacks in m/s and
// the relaxed groups, checked against the robot's real limits (|qd| <= velocity limit, q + qd
// dt within the limits, no motion outward from beyond a limit).
enum class CommandStatus : int { Ok = 0, Relaxed = 1, NotFinite = 2, SpeedFault = 3, PositionFault = 4 };
struct Command {
  CommandStatus status = CommandStatus::NotFinite;
  Vector7d qd = Vector7d::Zero();
  Eigen::Vector4d slack = Eigen::Vector4d::Zero();  // m/s
  int relaxed_mask = 0;  // bit k: group k relaxed
  int joint = -1;        // the joint of a fault
};
Command control_command(const ControlModel& model, const Vector7d& q, const double* x, int n);

// Bit j set when joint j's command qd[j] is at its box at q (within 1e-6 of its speed): what the
// box allows, not what the tracking asked for.
int saturated_mask(const ControlModel& model, const Vector7d& q, const Vector7d& qd);

// One control cycle in the core: sheris.control.Controller.step's work from the QP's build to
// the checked command (control_cycle.cpp; the Python path of Controller.step is its oracle).
// The solver: solve(self, warm, &iterations) -> solved (from the previous active set when warm,
// else from the cold start), its solution in x.
struct CycleSolver {
  void* self = nullptr;
  bool (*solve)(void* self, bool warm, int* iterations) = nullptr;
  const double* x = nullptr;
};
// The cycle's budget: budget_ns on the thread's CPU clock (thread_clock) or the wall clock,
// from the call's start; the wall clock is read first and bounds the thread's.
struct CycleBudget {
  long long budget_ns = 0;
  bool thread_clock = true;
};
enum class CycleOutcome : int {
  Command = 0,              // a checked command: ok or relaxed (command.status)
  BadInput = 1,             // qp_status QNotFinite or TargetNotFinite: nothing done
  DataNotFinite = 2,        // the QP data is not finite: a safe stop
  DeadlineBeforeSolve = 3,  // the budget was spent before the solve
  DeadlineAfterWarm = 4,    // ... after a failed warm-started solve (iterations: its)
  Fault = 5,                // the solution is beyond the robot's real limits (command.joint)
  NotSolved = 6,            // not solved (or not finite) after the cold retry: a safe stop
};
struct CycleResult {
  CycleOutcome outcome = CycleOutcome::BadInput;
  QPStatus qp_status = QPStatus::QNotFinite;
  int iterations = 0;  // over both attempts
  bool warm = false;   // whether the next solve may start from this one's active set
  Command command;
  int saturated = 0;   // saturated_mask of a command
};
// warm: the solver's warm flag on entry (DaqpQP.warm).
CycleResult control_cycle(const ControlModel& model, const Vector7d& q,
                          const ControlTarget& target, ControlWorkspace& ws,
                          const CycleSolver& solver, bool warm, const CycleBudget& budget);

}  // namespace sheris
