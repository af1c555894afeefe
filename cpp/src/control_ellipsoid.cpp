// Signed distance to the lens ellipsoid (axis-aligned in the base frame) for a point and for a
// segment, with the distance's gradient (docs/control.md, the lens row).
//
// Point: the closest surface point is x_i = a_i^2 y_i / (a_i^2 + t) (y = p - c), t the root
// of F(t) = sum (a_i y_i / (a_i^2 + t))^2 - 1 with t > -a_min^2 (Eberly, "Distance from a
// point to an ellipse, an ellipsoid, or a hyperellipsoid"); t > 0 outside, t < 0 inside. We
// solve for u = t + a_min^2 > 0, so the pole sits at u = 0 with shifts d_i = a_i^2 - a_min^2
// known exactly: F(u) = sum (c_i / (d_i + u))^2 - 1, c_i = a_i |y_i|, convex and decreasing.
// Bracket: F >= 0 at max_i (c_i - d_i) (one term alone reaches 1), F <= 0 at |c| (every
// denominator is >= u). Newton from the bracket's left end moves monotonically to the root;
// a bisection step is taken whenever Newton would leave the bracket or stalls (near the pole).
// Then y - x = t (y_i / (d_i + u)): the signed distance is t |v| with v_i = |y_i| / (d_i + u),
// and its gradient the outward unit normal at x, sign(y) v / |v| (outside and inside alike).
// The one degenerate case: inside, with y on the plane of the larger axes near the centre
// (the medial disc), u = 0 and x has a free component along the smallest axis.
//
// Segment: the signed distance to a convex body is a convex function of the point, so along a
// segment f(t) has one minimum; its derivative f'(t) = n(p(t)) . (b - a) is monotone, zero
// or at an end. Illinois regula falsi on f' finds it; the gradient at the minimiser is the
// normal there (envelope theorem: the minimiser's slide along the segment does not count).
#include <cmath>
#include <limits>

#include "control_internal.hpp"

namespace sheris {

using control_detail::kTinySquare;
using control_detail::Vector3d;

namespace {
constexpr int kRootIterations = 80;     // a cap: a few Newton steps are the rule
constexpr int kSegmentIterations = 120;  // a cap (a kink inside the lens: ~40 bisections)
constexpr double kEps = std::numeric_limits<double>::epsilon();
// Inside the lens the segment's search stops when its bracket is this short (m): the signed
// distance is 1-Lipschitz, so the end kept is then within this of the minimum. There f' may
// jump across zero (the medial axis) and the search bisects; run on to 4 eps in t, it made
// the controller's worst cycles (issue 9: the slowest build of the random-jump cases went
// from 210 to 60 us with this stop). Outside, f is smooth, the search converges
// superlinearly and goes on to 4 eps in t (the rows' gradients).
constexpr double kSegmentLength = 1e-15;
}  // namespace

LensDistance lens_distance(const ControlModel& m, const Vector3d& p) {
  double root = 0.0;
  return control_detail::lens_distance_from(m, p, root);
}

namespace control_detail {

LensDistance lens_distance_from(const ControlModel& m, const Vector3d& p, double& root) {
  const ControlParams& cp = m.p;
  const Vector3d y = p - cp.lens_centre;
  const Vector3d& a = cp.lens_semi_axes;
  const Vector3d& d = m.lens_shift;
  Vector3d c;
  bool pole = false;
  double lo = 0.0;
  for (int i = 0; i < 3; ++i) {
    c[i] = a[i] * std::abs(y[i]);
    if (c[i] > 0.0) {
      lo = std::max(lo, c[i] - d[i]);
      pole = pole || d[i] == 0.0;
    }
  }
  // f0: F at u -> 0+ without the smallest axes' terms (c_pole^2 their sum of squares)
  double f0 = -1.0, c_pole2 = 0.0;
  for (int i = 0; i < 3; ++i)
    if (d[i] > 0.0)
      f0 += (c[i] / d[i]) * (c[i] / d[i]);
    else
      c_pole2 += c[i] * c[i];
  double hi = c.norm();
  // Near the medial disc (f0 < 0, y nearly on the plane of the larger axes) the root sits
  // near the pole: F(u) <= c_pole^2 / u^2 + f0 bounds it by c_pole / sqrt(-f0), which keeps
  // the bracket at the root's scale however small u.
  if (f0 < 0.0) hi = std::min(hi, std::sqrt(c_pole2 / -f0));
  LensDistance out;
  if (!pole) {
    if (f0 <= 0.0) {  // the medial disc: u = 0, the rest of the surface point on a smallest axis
      Vector3d x = Vector3d::Zero();
      for (int i = 0; i < 3; ++i)
        if (d[i] > 0.0) x[i] = a[i] * a[i] * y[i] / d[i];
      int k = 0;
      while (d[k] != 0.0) ++k;
      x[k] = a[k] * std::sqrt(-f0);
      const Vector3d n = x.cwiseQuotient(a.cwiseAbs2());
      out.distance = -(y - x).norm();
      out.normal = n / n.norm();
      root = 0.0;
      return out;
    }
  }
  // From the hint when it lies inside the bracket (a nearby point's root: a step or two),
  // else from the bracket's left end.
  double u = root > lo && root < hi ? root : lo, step_old = hi - lo, step = step_old;
  for (int it = 0; it < kRootIterations; ++it) {
    double f = -1.0, df = 0.0;
    for (int i = 0; i < 3; ++i) {
      if (c[i] == 0.0) continue;
      const double q = 1.0 / (d[i] + u), r = c[i] * q;
      f += r * r;
      df -= 2.0 * r * r * q;
    }
    if (f > 0.0)
      lo = u;
    else if (f < 0.0)
      hi = u;
    else
      break;
    double next = u - f / df;
    // Converged: a step below rounding. Tested before the safeguard, which would otherwise
    // reject a step that rounds onto the bracket's end and bisect away from the root (then
    // ~10 bisections and Newton steps more, per point, to come back).
    if (std::abs(next - u) <= 2.0 * kEps * u) {
      u = next;
      break;
    }
    step_old = step;
    if (!(next > lo && next < hi) || std::abs(2.0 * f) > std::abs(step_old * df)) {
      step = 0.5 * (hi - lo);  // bisect: Newton would leave the bracket or is too slow
      next = lo + step;
    } else {
      step = next - u;
    }
    u = next;
    if (std::abs(step) <= 2.0 * kEps * u || hi - lo <= 2.0 * kEps * u) break;
  }
  root = u;
  const double t = u - m.lens_a2_min;
  Vector3d v;
  for (int i = 0; i < 3; ++i) v[i] = std::abs(y[i]) / (d[i] + u);
  const double len = v.norm();
  out.distance = t * len;
  for (int i = 0; i < 3; ++i) out.normal[i] = (y[i] < 0.0 ? -v[i] : v[i]) / len;
  return out;
}

}  // namespace control_detail

SegmentLensDistance segment_lens_distance(const ControlModel& m, const Vector3d& a,
                                          const Vector3d& b) {
  return control_detail::segment_lens_distance(m, a, b, lens_distance(m, a), lens_distance(m, b));
}

namespace control_detail {

SegmentLensDistance segment_lens_distance(const ControlModel& m, const Vector3d& a,
                                          const Vector3d& b, const LensDistance& at_a,
                                          const LensDistance& at_b) {
  const Vector3d ab = b - a;
  SegmentLensDistance out;
  out.d = at_a;
  out.point = a;
  const double g0 = at_a.normal.dot(ab);
  if (ab.squaredNorm() <= kTinySquare || g0 >= 0.0) return out;
  const double g1 = at_b.normal.dot(ab);
  if (g1 <= 0.0) {
    out.t = 1.0;
    out.point = b;
    out.d = at_b;
    return out;
  }
  double root = 0.0;  // the last point's root: the next one's start (the points converge)
  auto at = [&](double t) {
    out.t = t;
    out.point = a + t * ab;
    out.d = lens_distance_from(m, out.point, root);
    return out.d.normal.dot(ab);
  };
  // Illinois: regula falsi on the increasing f', the retained end's value halved when an end
  // is kept twice, so the bracket shrinks from both sides (superlinear), with a bisection
  // whenever two steps did not halve the bracket (f' jumps at a kink). It ends on the
  // bracket's end with the smaller |f'| (true values, not the halved ones): at a smooth
  // minimum the nearer to the root, at a kink (inside the lens, where f' jumps across zero)
  // within the bracket's width of it.
  double t0 = 0.0, t1 = 1.0, f0 = g0, f1 = g1, g_lo = g0, g_hi = g1;
  int kept = 0;
  double width_before = 2.0, width_last = 1.0;  // bracket widths one and two steps back
  // inside the lens the search may sit on a kink: stop at kSegmentLength there (see above)
  const double inside_tol = std::max(4.0 * kEps, kSegmentLength / std::sqrt(ab.squaredNorm()));
  for (int it = 0; it < kSegmentIterations &&
                   t1 - t0 > (out.d.distance < 0.0 ? inside_tol : 4.0 * kEps);
       ++it) {
    double t = (t0 * f1 - t1 * f0) / (f1 - f0);
    // bisect when outside the bracket or when two steps did not halve it (a kink of f)
    if (!(t > t0 && t < t1) || t1 - t0 > 0.5 * width_before) t = 0.5 * (t0 + t1);
    width_before = width_last;
    width_last = t1 - t0;
    const double g = at(t);
    if (g == 0.0) return out;
    if (g < 0.0) {
      t0 = t, f0 = g_lo = g;
      if (kept == -1) f1 *= 0.5;
      kept = -1;
    } else {
      t1 = t, f1 = g_hi = g;
      if (kept == 1) f0 *= 0.5;
      kept = 1;
    }
  }
  const double best = -g_lo < g_hi ? t0 : t1;
  if (out.t != best) {
    if (best == 0.0) {
      out.t = 0.0, out.point = a, out.d = at_a;
    } else if (best == 1.0) {
      out.t = 1.0, out.point = b, out.d = at_b;
    } else {
      at(best);
    }
  }
  return out;
}

}  // namespace control_detail
}  // namespace sheris
