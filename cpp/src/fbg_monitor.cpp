// ForceMonitor's per-sample evidence (sheris/fbg.hpp): monitor.py's _evidence on Eigen. The
// quantities it returns do not depend on the basis the SVD picks (the parity's projector, the
// common modes' pseudo-inverse and covariance), so they agree with numpy's to round-off.
#include <Eigen/Cholesky>
#include <Eigen/SVD>
#include <cstring>

#include "sheris/fbg.hpp"

namespace sheris {
namespace fbg {
namespace {
constexpr int kSegmentGratings[3][3] = {{0, 3, 6}, {1, 4, 7}, {2, 5, 8}};
constexpr int kUnknowns = 8;  // tip force in S (3), lateral sclera force (2), 3 common modes
// At most 9 rows, 8 columns: fixed-capacity storage, no heap allocation per sample
template <int Rows, int Cols>
using Small = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, Rows, Cols>;
using Column = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kGratings, 1>;
}  // namespace

namespace {

bool same_basis(const EvidenceBasis& b, const double p[3], double d, double sigma,
                const bool bad[kGratings]) {
  // bit for bit (a -0.0 is not a 0.0 here)
  if (!b.valid || std::memcmp(b.p, p, sizeof b.p) != 0 || std::memcmp(&b.d, &d, sizeof d) != 0 ||
      std::memcmp(&b.sigma, &sigma, sizeof sigma) != 0)
    return false;
  for (int k = 0; k < kGratings; ++k)
    if (b.bad[k] != bad[k]) return false;
  return true;
}

// The part of the evidence that depends on the geometry, sigma and the bad gratings only
bool make_basis(const MonitorModel& m, const double p[3], double d, double sigma,
                const bool bad[kGratings], EvidenceBasis& b) {
  // H: dM/dθ per segment (rows M_x, M_y), through its matrix into its three shifts
  Eigen::Matrix<double, kGratings, kUnknowns> H = Eigen::Matrix<double, kGratings, kUnknowns>::Zero();
  for (int j = 0; j < 3; ++j) {
    const double a = m.a[j], P2 = p[2] + a;
    double Mx[5] = {0.0, -P2, p[1], 0.0, 0.0};
    double My[5] = {P2, 0.0, -p[0], 0.0, 0.0};
    if (a > d) {
      Mx[4] = -(a - d);
      My[3] = a - d;
    }
    double load[2][5];
    for (int k = 0; k < 5; ++k) {
      load[0][k] = j == 0 ? My[k] / m.lever_I : Mx[k];
      load[1][k] = j == 0 ? -Mx[k] / m.lever_I : My[k];
    }
    for (int r = 0; r < 3; ++r) {
      const int row = kSegmentGratings[j][r];
      for (int k = 0; k < 5; ++k)
        H(row, k) = (m.K[j][r][0] * load[0][k] + m.K[j][r][1] * load[1][k]) / sigma;
      H(row, 5 + j) = 1.0;
    }
  }
  b.valid = false;
  int* good = b.good;
  int n = 0;
  for (int k = 0; k < kGratings; ++k)
    if (!bad[k]) good[n++] = k;
  b.n = n;
  if (n == 0) return false;
  Small<kGratings, kUnknowns> Hg(n, kUnknowns);
  for (int i = 0; i < n; ++i) Hg.row(i) = H.row(good[i]);
  Eigen::JacobiSVD<Small<kGratings, kUnknowns>> svd(Hg, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const auto& S = svd.singularValues();
  int rank = 0;
  for (int i = 0; i < S.size(); ++i) rank += S[i] > S[0] * 1e-9;
  const auto& U = svd.matrixU();
  const auto& V = svd.matrixV();
  // parity: the left null space N = U[:, rank:] (noise only if the model holds)
  b.N = U.rightCols(n - rank);
  // common modes: c = (H⁺ x)[5:] and its covariance
  const Small<kUnknowns, kUnknowns> Vs = V.leftCols(rank) * S.head(rank).cwiseInverse().asDiagonal();
  b.G = Vs.bottomRows(3) * U.leftCols(rank).transpose();  // (3, n)
  b.cov = Vs.bottomRows(3) * Vs.bottomRows(3).transpose();
  for (int i = 0; i < 3; ++i) b.p[i] = p[i];
  b.d = d, b.sigma = sigma;
  for (int k = 0; k < kGratings; ++k) b.bad[k] = bad[k];
  b.valid = true;
  return true;
}

}  // namespace

bool monitor_evidence(const MonitorModel& m, const double x[kGratings], const double p[3],
                      double d, double sigma, const bool bad[kGratings], const bool warm[3],
                      const double pred[3], const double n_eff[3], double dA[kGratings],
                      double dC[kGratings], double c[3], bool usable[3], EvidenceBasis* cache) {
  // the basis of the previous sample when its inputs are the same (a held configuration):
  // the same numbers as computing it again
  EvidenceBasis local;
  EvidenceBasis& b = cache != nullptr ? *cache : local;
  if (!same_basis(b, p, d, sigma, bad) && !make_basis(m, p, d, sigma, bad, b)) return false;
  const int n = b.n;
  const int* good = b.good;
  const Small<kGratings, kGratings>& N = b.N;
  const Small<3, kGratings>& G = b.G;
  const Eigen::Matrix3d& cov = b.cov;
  Column xg(n);
  for (int i = 0; i < n; ++i) xg[i] = (x[good[i]] - m.bias[good[i]]) / sigma;
  const Column z_parity = N.transpose() * xg;
  const Eigen::Vector3d cm = G * xg * sigma;
  int ready[3], r = 0;
  for (int j = 0; j < 3; ++j) {
    const auto& g = kSegmentGratings[j];
    usable[j] = !(bad[g[0]] || bad[g[1]] || bad[g[2]]) && cov(j, j) > 0.0;
    c[j] = cm[j];
    if (usable[j] && warm[j]) ready[r++] = j;
  }
  Column A = N * z_parity;
  Column C = N.rowwise().squaredNorm();
  if (r > 0) {
    // against the baseline, whose own uncertainty (a line through n_eff samples) adds 4/n_eff
    Small<3, 3> Cr(r, r);
    Small<3, kGratings> Gr(r, n);
    Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 3, 1> innovation(r);
    for (int i = 0; i < r; ++i) {
      for (int k = 0; k < r; ++k) Cr(i, k) = cov(ready[i], ready[k]);
      Cr(i, i) *= 1.0 + 4.0 / n_eff[ready[i]];
      Gr.row(i) = G.row(ready[i]);
      innovation[i] = (cm[ready[i]] - pred[ready[i]]) / sigma;
    }
    const Eigen::LLT<Small<3, 3>> llt(Cr);
    if (llt.info() != Eigen::Success) return false;
    const Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 3, 1> z = llt.matrixL().solve(innovation);
    const Small<kGratings, 3> signatures = llt.matrixL().solve(Gr).transpose();  // (n, r)
    A += signatures * z;
    C += signatures.rowwise().squaredNorm();
  }
  for (int k = 0; k < kGratings; ++k) dA[k] = dC[k] = 0.0;
  for (int i = 0; i < n; ++i) dA[good[i]] = A[i], dC[good[i]] = C[i];
  return true;
}

}  // namespace fbg
}  // namespace sheris
