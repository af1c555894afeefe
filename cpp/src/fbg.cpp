// The FBG instrument's one-sample path (sheris/fbg.hpp): the arithmetic of sheris.force's
// geometry.py, sensor.py and closed_form.py, term by term in their order (Python evaluates
// a + b + c as (a + b) + c, a * b * c as (a * b) * c), so the results equal numpy's bit for bit.
//
// A contracted a * b + c (one FMA, one rounding) would differ from numpy's two roundings: keep
// the compiler from fusing, whatever the target.
// CMakeLists.txt compiles this file with -ffp-contract=off (not GCC's `#pragma GCC optimize`,
// which also stopped the inlining of every function after it, Eigen's included).
#if defined(__clang__)
#pragma clang fp contract(off)
#endif

#include "sheris/fbg.hpp"

#include <cmath>
#include <limits>

#include "chain.hpp"
#include "sheris/kinematics.hpp"

namespace sheris {
namespace fbg {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
// closed_form.py's RHO_EPS and RESIDUAL_ROUNDOFF
constexpr double kRhoEps = 1e-12;
constexpr double kResidualRoundoff = 1e-9;
// Interrogator order: grating k of segment j is shift 3k + j.
constexpr int kSegmentGratings[3][3] = {{0, 3, 6}, {1, 4, 7}, {2, 5, 8}};

// Python's max(x, 0.0) and numpy.maximum(x, 0.0) alike: x unless 0.0 > x (NaN and -0.0 stay).
inline double max0(double x) { return 0.0 > x ? 0.0 : x; }

}  // namespace

Eigen::Isometry3d snake_base_at_zero(const Model& model) {
  detail::SherChain chain;
  detail::sher_chain(model, Vector7d::Zero(), chain);
  return detail::snake_base_from_tilt(model, chain.frame[kSherJoints - 1]);
}

ShaftColumns shaft_columns(const Model& model, const Shaft& k, const Vector7d& q) {
  const Eigen::Matrix4d T = forward(model, q).matrix();
  // forward() at q with SHER's joints at zero: SHER's chain does not depend on the snake's
  // joints, so its snake base is the one computed once; the same walk from there
  Eigen::Matrix3d R = k.snake_base_zero.linear();
  Eigen::Vector3d p = k.snake_base_zero.translation();
  detail::walk_snake(model, q[5], q[6], R, p, detail::NoVisit{});
  Eigen::Matrix4d Z = Eigen::Matrix4d::Identity();
  Z.topLeftCorner<3, 3>() = R;
  Z.topRightCorner<3, 1>() = p;
  const auto& a = k.R0_t;
  ShaftColumns c;
  // R_ST = R0ᵀ R_zero; p_TS = R0ᵀ (p_zero - p0)
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      c.R_st[i][j] = a[i][0] * Z(0, j) + a[i][1] * Z(1, j) + a[i][2] * Z(2, j);
  const double d0 = Z(0, 3) - k.p0[0], d1 = Z(1, 3) - k.p0[1], d2 = Z(2, 3) - k.p0[2];
  for (int i = 0; i < 3; ++i) c.p[i] = a[i][0] * d0 + a[i][1] * d1 + a[i][2] * d2;
  // R_BS = R_BT R_STᵀ; p_S = p_T - R_BS p_TS
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      c.R_bs[i][j] = T(i, 0) * c.R_st[j][0] + T(i, 1) * c.R_st[j][1] + T(i, 2) * c.R_st[j][2];
  for (int i = 0; i < 3; ++i)
    c.s[i] = T(i, 3) - (c.R_bs[i][0] * c.p[0] + c.R_bs[i][1] * c.p[1] + c.R_bs[i][2] * c.p[2]);
  c.dist = c.R_bs[0][2] * (c.s[0] - k.trocar[0]) + c.R_bs[1][2] * (c.s[1] - k.trocar[1]) +
           c.R_bs[2][2] * (c.s[2] - k.trocar[2]);
  return c;
}

// ---- forward model (sensor.py: load_columns, _shift_columns) ------------------------------------

void wavelength_shifts(const SensorModel& m, const ShaftColumns& c, const double f_tip[3],
                       const double f_sclera[3], const double dT[3], double out[kGratings]) {
  const auto& R = c.R_bs;
  const double z0 = R[0][2], z1 = R[1][2], z2 = R[2][2];
  double R_bt[3][3];  // R_BS R_ST
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      R_bt[i][j] = R[i][0] * c.R_st[0][j] + R[i][1] * c.R_st[1][j] + R[i][2] * c.R_st[2][j];
  double f[3], tip[3];
  for (int i = 0; i < 3; ++i) {
    f[i] = R_bt[i][0] * f_tip[0] + R_bt[i][1] * f_tip[1] + R_bt[i][2] * f_tip[2];
    tip[i] = c.s[i] + (R[i][0] * c.p[0] + R[i][1] * c.p[1] + R[i][2] * c.p[2]);
  }
  const double contact[3] = {c.s[0] - c.dist * z0, c.s[1] - c.dist * z1, c.s[2] - c.dist * z2};
  const double* fs = f_sclera;
  for (int j = 0; j < 3; ++j) {
    const double a = m.a[j];
    const double section[3] = {c.s[0] - a * z0, c.s[1] - a * z1, c.s[2] - a * z2};
    const double r0 = tip[0] - section[0], r1 = tip[1] - section[1], r2 = tip[2] - section[2];
    const double u0 = contact[0] - section[0], u1 = contact[1] - section[1],
                 u2 = contact[2] - section[2];
    // the tip force's moment, plus the sclera force's where it loads (else + 0.0, as Python)
    const bool loaded = a > c.dist;
    const double mx = (r1 * f[2] - r2 * f[1]) + (loaded ? u1 * fs[2] - u2 * fs[1] : 0.0);
    const double my = (r2 * f[0] - r0 * f[2]) + (loaded ? u2 * fs[0] - u0 * fs[2] : 0.0);
    const double mz = (r0 * f[1] - r1 * f[0]) + (loaded ? u0 * fs[1] - u1 * fs[0] : 0.0);
    const double m_x = R[0][0] * mx + R[1][0] * my + R[2][0] * mz;  // in S
    const double m_y = R[0][1] * mx + R[1][1] * my + R[2][1] * mz;
    const double l0 = j == 0 ? m_y / m.lever_I : m_x;
    const double l1 = j == 0 ? -m_x / m.lever_I : m_y;
    const double t = m.c_T * dT[j];
    for (int r = 0; r < 3; ++r) {
      const int k = kSegmentGratings[j][r];
      out[k] = (m.K[j][r][0] * l0 + m.K[j][r][1] * l1 + t) + m.bias[k];
    }
  }
}

void clamp_to_band(double saturation, double x[kGratings]) {
  for (int k = 0; k < kGratings; ++k) {
    double v = x[k] < -saturation ? -saturation : x[k];  // NaN compares false: stays NaN
    x[k] = v > saturation ? saturation : v;
  }
}

// ---- estimator (closed_form.py: solve; status.py: grating_faults) ------------------------------

void solve(const EstimatorModel& m, const double x_in[kGratings], const ShaftColumns& g,
           double var0, const bool dead[kGratings], Estimate& out) {
  // grating faults: non-finite, out of band, known dead; with zero_is_dead an exact 0.0 unless
  // its whole segment reads 0.0 (noise-free data of an unloaded segment)
  std::int64_t status = 0;
  bool bad[kGratings], zero[kGratings];
  bool any_dead = false;
  for (int k = 0; k < kGratings; ++k) {
    const bool finite = std::isfinite(x_in[k]);
    const bool saturated = finite && std::abs(x_in[k]) >= m.saturation;
    if (!finite) status |= kNonfinite;
    if (saturated) status |= kSaturated;
    bad[k] = !finite || saturated || dead[k];
    any_dead = any_dead || dead[k];
    zero[k] = x_in[k] == 0.0;
  }
  if (any_dead) status |= kDeadGrating;
  if (m.zero_is_dead) {
    for (const auto& seg : kSegmentGratings) {
      const bool live = !(zero[seg[0]] && zero[seg[1]] && zero[seg[2]]);
      for (int k : seg) zero[k] = zero[k] && live;
    }
    for (int k = 0; k < kGratings; ++k)
      if (zero[k]) bad[k] = true, status |= kDeadGrating;
  }
  // a faulty grating reads zero (its outputs are NaN below): no NaN in the math
  double x[kGratings];
  for (int k = 0; k < kGratings; ++k) x[k] = bad[k] ? 0.0 : x_in[k] - m.bias[k];
  const double xI0 = x[0], xII0 = x[1], xIII0 = x[2], xI1 = x[3], xII1 = x[4], xIII1 = x[5],
               xI2 = x[6], xII2 = x[7], xIII2 = x[8];
  const bool bI = bad[0] || bad[3] || bad[6];
  const bool bII = bad[1] || bad[4] || bad[7];
  const bool bIII = bad[2] || bad[5] || bad[8];
  const double third = 1.0 / 3.0, limit = m.drift_limit;
  const bool drift = (std::abs(xI0 * third + xI1 * third + xI2 * third) > limit && !bI) ||
                     (std::abs(xII0 * third + xII1 * third + xII2 * third) > limit && !bII) ||
                     (std::abs(xIII0 * third + xIII1 * third + xIII2 * third) > limit && !bIII);
  if (drift) status |= kDrift;
  const auto& W0 = m.W[0];
  const auto& W1 = m.W[1];
  const auto& W2 = m.W[2];
  const double yI0 = xI0 * W0[0][0] + xI1 * W0[1][0] + xI2 * W0[2][0];
  const double yI1 = xI0 * W0[0][1] + xI1 * W0[1][1] + xI2 * W0[2][1];
  const double yII0 = xII0 * W1[0][0] + xII1 * W1[1][0] + xII2 * W1[2][0];
  const double yII1 = xII0 * W1[0][1] + xII1 * W1[1][1] + xII2 * W1[2][1];
  const double yIII0 = xIII0 * W2[0][0] + xIII1 * W2[1][0] + xIII2 * W2[2][0];
  const double yIII1 = xIII0 * W2[0][1] + xIII1 * W2[1][1] + xIII2 * W2[2][1];

  // ---- geometry: lateral basis e (toward the tip's offset), e⊥; levers
  const double aI = m.a[0], aII = m.a[1], aIII = m.a[2];
  const double* lc = m.lever_constants;
  const double dl = lc[0], abar = lc[1], da_II = lc[2], da_III = lc[3], neg_da_II = lc[4],
               n_inv_dl = lc[5], inv_dl = lc[6], h1 = lc[7], h2 = lc[8];
  const double p0 = g.p[0], p1 = g.p[1], p2 = g.p[2], d = g.dist;
  const double rho = std::hypot(p0, p1);
  const bool straight = rho < kRhoEps;
  const double rho_safe = straight ? 1.0 : rho;
  const double ex = straight ? 1.0 : p0 / rho_safe;
  const double ey = straight ? 0.0 : p1 / rho_safe;
  const double al_I = p2 + aI, al_II = p2 + aII, al_III = p2 + aIII;
  const double rho2 = rho * rho;
  const double pn2 = al_I * al_I + rho2;
  const double pn = std::sqrt(pn2);
  const double nu = straight ? 1.0 : rho / pn;
  const double kq_II = al_II / al_I, kq_III = al_III / al_I;
  const double kp_II = (al_II * al_I + rho2) / pn2, kp_III = (al_III * al_I + rho2) / pn2;
  const double l_II = aII - d, l_III = aIII - d;
  double D = -dl * (d - aI);
  D = D == 0.0 ? 1.0 : D;

  const double ney = -ey;
  const double P0 = ex * yI0 + ey * yI1, P1 = ex * yII0 + ey * yII1, P2 = ex * yIII0 + ey * yIII1;
  const double Q0 = ney * yI0 + ex * yI1, Q1 = ney * yII0 + ex * yII1,
               Q2 = ney * yIII0 + ex * yIII1;
  const double ex2 = ex * ex, ey2 = ey * ey, exy = ex * ey, exy2 = 2 * ex * ey;
  const double cos2 = ex2 - ey2;

  const double C00 = m.cov[0][0], C01 = m.cov[0][1], C11 = m.cov[0][2];
  const double D00 = m.cov[1][0], D01 = m.cov[1][1], D11 = m.cov[1][2];
  const double E00 = m.cov[2][0], E01 = m.cov[2][1], E11 = m.cov[2][2];
  const double spp0 = ex2 * C00 + exy2 * C01 + ey2 * C11, sqq0 = ey2 * C00 - exy2 * C01 + ex2 * C11;
  const double spp1 = ex2 * D00 + exy2 * D01 + ey2 * D11, sqq1 = ey2 * D00 - exy2 * D01 + ex2 * D11;
  const double spp2 = ex2 * E00 + exy2 * E01 + ey2 * E11, sqq2 = ey2 * E00 - exy2 * E01 + ex2 * E11;
  const double spq0 = exy * (C11 - C00) + cos2 * C01;
  const double spq1 = exy * (D11 - D00) + cos2 * D01;
  const double spq2 = exy * (E11 - E00) + cos2 * E01;

  // ---- coefficient triples on (segment I, II, III) readings
  const double inv_al = 1.0 / al_I, inv_pn = 1.0 / pn;
  const double g_p = l_III * kp_II - l_II * kp_III;
  const double f0 = g_p / D / nu, f1 = -l_III / D / nu, f2 = l_II / D / nu;
  const double sp0 = (da_II * kp_III - da_III * kp_II) / D, sp1 = da_III / D, sp2 = neg_da_II / D;
  const double sq0 = -1.0 / al_I, sq1 = n_inv_dl, sq2 = inv_dl;
  const double dk_q = kq_II - kq_III, dk_p = kp_II - kp_III;
  const double fs_q0 = dk_q / dl, fs_p0 = dk_p / dl;
  const double h_q0 = abar * dk_q / dl + 0.5 * (kq_II + kq_III);
  const double h_p0 = abar * dk_p / dl + 0.5 * (kp_II + kp_III);
  const double r_q0 = (l_III * kq_II - l_II * kq_III) / dl, r_p0 = g_p / dl;
  const double r1 = -l_III / dl, r2 = l_II / dl;
  const double r11 = r1 * r1, r22 = r2 * r2;

  // ---- tip force: u = (across, in-plane ⊥ lever, along lever) in basis [e⊥, m, n]
  const double u0 = inv_al * Q0, u1 = inv_pn * P0, u2 = f0 * P0 + f1 * P1 + f2 * P2;
  const double cu00 = var0 * (inv_al * inv_al * sqq0);
  const double cu11 = var0 * (inv_pn * inv_pn * spp0);
  const double cu22 = var0 * (f0 * f0 * spp0 + f1 * f1 * spp1 + f2 * f2 * spp2);
  const double cu01 = var0 * (inv_al * inv_pn * spq0);
  const double cu02 = var0 * (inv_al * f0 * spq0);
  const double cu12 = var0 * (inv_pn * f0 * spp0);
  const double f_std = straight ? kInf : std::sqrt(cu22);

  const bool outside_I = d <= aI, inside_II = d >= aII;
  if (outside_I) status |= kSegmentIOutside;
  if (inside_II) status |= kSegmentIIInside;
  const bool tip_unknown = bI || outside_I;
  const bool sclera_unknown = tip_unknown || bII || bIII || inside_II;
  const bool observable = !straight && f_std <= m.axial_std_limit && !sclera_unknown;
  const double obs = 1.0 * observable;

  // the basis [e⊥, m, n] in S (columns), then in T: M = R_STᵀ basis
  const double basis[3][3] = {{ney, al_I * ex / pn, rho * ex / pn},
                              {ex, al_I * ey / pn, rho * ey / pn},
                              {0.0, -rho / pn, al_I / pn}};
  double M[3][3];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      M[i][j] = g.R_st[0][i] * basis[0][j] + g.R_st[1][i] * basis[1][j] +
                g.R_st[2][i] * basis[2][j];
  const double ou2 = obs * u2;
  const double wc22 = obs * obs * cu22, wc02 = obs * cu02, wc12 = obs * cu12;
  double t[3], tv[3];
  for (int i = 0; i < 3; ++i) {
    const double a0 = M[i][0], a1 = M[i][1], a2 = M[i][2];
    t[i] = a0 * u0 + a1 * u1 + a2 * ou2;
    tv[i] = a0 * a0 * cu00 + a1 * a1 * cu11 + a2 * a2 * wc22 + 2.0 * (a0 * a1 * cu01) +
            2.0 * (a0 * a2 * wc02) + 2.0 * (a1 * a2 * wc12);
  }

  // ---- sclera force in B
  const double fs_p = sp0 * P0 + sp1 * P1 + sp2 * P2;
  const double fs_q = sq0 * Q0 + sq1 * Q1 + sq2 * Q2;
  const double v_p = var0 * (sp0 * sp0 * spp0 + sp1 * sp1 * spp1 + sp2 * sp2 * spp2);
  const double v_q = var0 * (sq0 * sq0 * sqq0 + sq1 * sq1 * sqq1 + sq2 * sq2 * sqq2);
  const double v_pq = var0 * (sp0 * sq0 * spq0 + sp1 * sq1 * spq1 + sp2 * sq2 * spq2);
  const auto& R = g.R_bs;
  double sc[3], sv[3];
  for (int i = 0; i < 3; ++i) {
    const double mp = R[i][0] * ex + R[i][1] * ey, mq = R[i][0] * ney + R[i][1] * ex;
    sc[i] = mp * fs_p + mq * fs_q;
    sv[i] = mp * mp * v_p + 2 * mp * mq * v_pq + mq * mq * v_q;
  }

  // ---- contact location: weighted least squares of h = d·Fs' over both directions
  const double fq = fs_q0 * Q0 + n_inv_dl * Q1 + inv_dl * Q2;
  const double fp = fs_p0 * P0 + n_inv_dl * P1 + inv_dl * P2;
  const double hq = h_q0 * Q0 + h1 * Q1 + h2 * Q2;
  const double hp = h_p0 * P0 + h1 * P1 + h2 * P2;
  const double vq = var0 * (r_q0 * r_q0 * sqq0 + r11 * sqq1 + r22 * sqq2);
  const double vp = var0 * (r_p0 * r_p0 * spp0 + r11 * spp1 + r22 * spp2);
  const double vqp = var0 * (r_q0 * r_p0 * spq0 + r11 * spq1 + r22 * spq2);
  const double lever_share = (d - aI) * (rho / pn) * m.axial_force_bound;
  const double nuis2 = straight ? 0.0 : lever_share * lever_share;
  const double vpn = vp + nuis2;
  const double wp = vq / vpn;
  const double fq2 = fq * fq, fp2 = fp * fp;
  const double S = fq2 + wp * fp2;
  const bool located = S > 1e-24;
  const double S_safe = located ? S : 1.0;
  const double depth = (hq * fq + wp * hp * fp) / S_safe;
  const double k1 = fq / S_safe, k2 = wp * fp / S_safe;
  const double depth_std = std::sqrt(max0(k1 * k1 * vq + 2 * k1 * k2 * vqp + k2 * k2 * vpn));
  const double loc = std::sqrt(fq2 + fp2 * vp / vpn);
  const bool depth_known = !sclera_unknown && loc >= m.depth_force_threshold && located;
  const bool depth_unknown = !depth_known;
  const bool mismatch = depth_known && std::abs(depth - d) > m.mismatch_sigma * depth_std;
  const double k_sigma = m.mismatch_sigma;
  const double r_q = hq - d * fq, r_p = hp - d * fp;
  const bool off_q = std::abs(r_q) > k_sigma * std::sqrt(vq) +
                                         kResidualRoundoff * (std::abs(hq) + std::abs(d * fq));
  const bool off_p = straight && std::abs(r_p) > k_sigma * std::sqrt(vp) +
                                                     kResidualRoundoff * (std::abs(hp) + std::abs(d * fp));
  const bool inconsistent = !sclera_unknown && (off_q || off_p);
  if (!observable) status |= kAxialUnobservable;
  if (depth_unknown) status |= kDepthUnknown;
  if (mismatch) status |= kContactMismatch;
  if (tip_unknown) status |= kTipUnknown;
  if (sclera_unknown) status |= kScleraUnknown;
  if (inconsistent) status |= kInconsistent;

  const double shown = depth_known ? depth : 0.0;
  // pack_one's buffer, with the unknown outputs NaN
  double* v = out.values;
  for (int i = 0; i < 3; ++i) {
    v[i] = tip_unknown ? kNaN : t[i];
    v[3 + i] = tip_unknown ? kNaN : std::sqrt(max0(tv[i]));
    v[6 + i] = M[i][2];  // the lever direction in T
    v[9 + i] = sclera_unknown ? kNaN : sc[i];
    v[12 + i] = sclera_unknown ? kNaN : std::sqrt(max0(sv[i]));
    v[15 + i] = depth_unknown ? kNaN : g.s[i] - shown * R[i][2];
  }
  v[18] = sclera_unknown ? kNaN : f_std;
  v[19] = depth_unknown ? kNaN : depth;
  v[20] = depth_unknown ? kNaN : depth_std;
  v[21] = sclera_unknown ? kNaN : loc;
  v[22] = d;
  out.observable = observable;
  for (int k = 0; k < kGratings; ++k) out.bad[k] = bad[k];
  out.status = status;
}

bool within_limits(const EstimatorModel& m, const Vector7d& q) {
  for (int i = 0; i < kJoints; ++i)
    if (!(m.lower[i] <= q[i] && q[i] <= m.upper[i])) return false;
  return true;
}

void mark_out_of_limits(Estimate& e) {
  // every estimated field (all but the lever direction and the kinematic dist)
  for (int i = 0; i < kEstimateValues; ++i)
    if (!(i >= 6 && i < 9) && i != 22) e.values[i] = kNaN;
  e.observable = false;
  e.status |= kOutOfLimits | kTipUnknown | kScleraUnknown | kDepthUnknown | kAxialUnobservable;
}

}  // namespace fbg
}  // namespace sheris
