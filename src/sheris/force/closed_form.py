"""The estimator's closed form: forces, depth and their std from the 9 shifts, per chunk.

Every segment's three shifts give, after removing their common mode (temperature, axial
strain), two numbers: with ``y_j`` the lateral bending moment at segment j turned by -90° about
the shaft (``(M_y, -M_x)`` in S, N·m), the forward model says

    y_j = (p_z + a_j) F_lat - F_z p_xy + max(a_j - d, 0) F_s

(tip force F in S at the tip p = p_TS, sclera force F_s at ``d`` proximal of S). In the lateral
basis ``e = p_xy / |p_xy|``, ``e⊥`` this splits into two small systems solved in closed form:

* segment I alone gives the two tip force components perpendicular to its lever arm
  ``p_It = p + a_I z`` (the seed's two lateral equations, with the bent snake's lever);
* the component ``f`` along the lever makes no moment at segment I and, at II and III, the
  moment of a force at segment I: it is separable from the sclera force only with the contact
  location, so it uses the kinematic ``d``; its std grows as ``1/|p_xy|`` and it is reported
  only when that std is below ``axial_std_limit`` (never for a straight snake). The seed's
  no-torsion equation cannot help: with segment I's two readings it forms the rows of
  ``[p_It]×`` (rank 2, null space ``p_It``); by ``p_It · (p_It × F) = 0`` and ``(p_It)_z > 0`` the
  torsion is fixed by the two readings, so setting it to zero only contradicts them when the
  tip force twists segment I;
* the sclera force: across the bend plane (``e⊥``) it is the seed's moment difference over Δl
  minus the tip force; in the bend plane it is solved together with ``f`` at the kinematic
  ``d``;
* the contact location from the moments alone (the seed's ``d = |τ_s| / |F_s|``, as a
  weighted least squares over both directions); in the bend plane the unobserved ``f`` could
  fake a contact, so that direction counts only as much as ``axial_force_bound`` allows.

All outputs are linear in the shifts (given the configuration) except the depth, so their
standard deviations follow exactly (depth: to first order) from the white noise of the
gratings, ``noise_std / sqrt(n_averaged)``.
"""

from __future__ import annotations

import numpy as np

from .geometry import ShaftGeometry
from .params import GRATINGS, SEGMENT_GRATINGS, Calibration, SensorParams
from .status import Status, grating_faults, segment_faults

#: A tip this close to the shaft axis (m) is a straight snake: no in-bend direction.
RHO_EPS = 1e-12

#: Output arrays of :func:`solve`, in the order of ``ForceEstimate``'s fields.
FIELDS = ("tip_force_in_tip", "tip_force_std_in_tip", "axial_observable",
          "lever_direction_in_tip", "axial_std", "sclera_force_in_base",
          "sclera_force_std_in_base", "insertion_depth", "insertion_depth_std",
          "locating_force", "contact_point_in_base", "kinematic_insertion_depth", "status",
          "bad_gratings")


class ReadoutModel:
    """Frozen numbers the estimator uses: readout matrix and unit noise covariances."""

    def __init__(self, params: SensorParams, calibration: Calibration, lever_I: float):
        self.params = params
        self.settings = params.estimator
        self.calibration = calibration
        self.lever_I = lever_I
        self.a = np.array(params.segment_positions, dtype=float)
        # y = (shifts - bias) @ W: common mode projected out, then the least-squares 2-vector.
        P = np.eye(3) - 1.0 / 3.0
        turn = np.array([[0.0, 1.0], [-1.0, 0.0]])  # (M_x, M_y) -> (M_y, -M_x)
        W = np.zeros((GRATINGS, 6))
        for j, K in enumerate(calibration.matrices):
            C = np.linalg.pinv(P @ K) @ P
            T = lever_I * np.eye(2) if j == 0 else turn
            W[list(SEGMENT_GRATINGS[j]), 2 * j:2 * j + 2] = (T @ C).T
        self.W = W
        cov = W.T @ W  # per unit grating variance; block diagonal (disjoint gratings)
        self.unit_cov = np.stack([cov[2 * j:2 * j + 2, 2 * j:2 * j + 2] for j in range(3)])
        self.segment_means = np.zeros((GRATINGS, 3))
        for j, idx in enumerate(SEGMENT_GRATINGS):
            self.segment_means[list(idx), j] = 1.0 / 3.0


def solve(m: ReadoutModel, shifts: np.ndarray, g: ShaftGeometry, sigma: float,
          dead: np.ndarray) -> dict:
    """The closed form on one chunk; ``g`` has the chunk's rows or 1 row."""
    s = m.settings
    n = len(shifts)
    bad, status = grating_faults(shifts, m.params.saturation, dead)
    seg_bad = segment_faults(bad)
    x = np.where(bad, 0.0, shifts - m.calibration.bias)
    common = x @ m.segment_means
    # a faulty grating leaves its segment's common mode unknown, not drifting
    drift = (np.abs(common) > s.drift_limit) & ~seg_bad
    status |= np.where(drift.any(axis=1), int(Status.DRIFT), 0)
    y = x @ m.W  # (n, 6): y_I, y_II, y_III as (along x_S, along y_S) pairs

    # ---- geometry: lateral basis e (toward the tip's offset), e⊥; levers --------------------
    aI, aII, aIII = m.a
    dl = aIII - aII
    p = g.tip_in_snake_base
    rho = np.hypot(p[:, 0], p[:, 1])
    straight = rho < RHO_EPS
    rho_safe = np.where(straight, 1.0, rho)
    ex = np.where(straight, 1.0, p[:, 0] / rho_safe)
    ey = np.where(straight, 0.0, p[:, 1] / rho_safe)
    al_I, al_II, al_III = p[:, 2] + aI, p[:, 2] + aII, p[:, 2] + aIII
    pn2 = al_I ** 2 + rho ** 2
    pn = np.sqrt(pn2)
    nu = np.where(straight, 1.0, rho / pn)
    kq_II, kq_III = al_II / al_I, al_III / al_I                     # across the bend
    kp_II, kp_III = (al_II * al_I + rho ** 2) / pn2, (al_III * al_I + rho ** 2) / pn2  # in it
    d = g.dist
    l_II, l_III = aII - d, aIII - d
    D = -dl * (d - aI)
    D = np.where(D == 0.0, 1.0, D)
    abar = 0.5 * (aII + aIII)

    # readings along e (P) and e⊥ (Q), per segment
    P = [ex * y[:, 2 * b] + ey * y[:, 2 * b + 1] for b in range(3)]
    Q = [-ey * y[:, 2 * b] + ex * y[:, 2 * b + 1] for b in range(3)]
    # unit-noise covariances of (P_b, Q_b)
    C = m.unit_cov
    spp = [ex * ex * C[b, 0, 0] + 2 * ex * ey * C[b, 0, 1] + ey * ey * C[b, 1, 1] for b in range(3)]
    sqq = [ey * ey * C[b, 0, 0] - 2 * ex * ey * C[b, 0, 1] + ex * ex * C[b, 1, 1] for b in range(3)]
    spq = [ex * ey * (C[b, 1, 1] - C[b, 0, 0]) + (ex * ex - ey * ey) * C[b, 0, 1]
           for b in range(3)]
    var0 = sigma ** 2

    def val(c, R):
        return c[0] * R[0] + c[1] * R[1] + c[2] * R[2]

    def cov(c1, c2, S):
        return var0 * (c1[0] * c2[0] * S[0] + c1[1] * c2[1] * S[1] + c1[2] * c2[2] * S[2])

    zero = 0.0 * d
    # ---- coefficient triples on (segment I, II, III) readings --------------------------------
    c_Fq = (1.0 / al_I, zero, zero)                       # tip, across the bend
    c_Fm = (1.0 / pn, zero, zero)                         # tip, in the bend plane ⊥ lever
    c_g = ((l_III * kp_II - l_II * kp_III) / D, -l_III / D, l_II / D)
    c_f = tuple(c / nu for c in c_g)                      # tip, along the lever
    c_sp = (((aII - aI) * kp_III - (aIII - aI) * kp_II) / D, (aIII - aI) / D, -(aII - aI) / D)
    c_sq = (-1.0 / al_I, -1.0 / dl + zero, 1.0 / dl + zero)

    def locating(kII, kIII):
        """The seed's slope Fs' = Δτ/Δl, h = d·Fs', and the residual r = h - d·Fs' at the
        kinematic d (its noise sets the weights)."""
        fs = ((kII - kIII) / dl, -1.0 / dl + zero, 1.0 / dl + zero)
        h = (abar * (kII - kIII) / dl + 0.5 * (kII + kIII), -abar / dl - 0.5 + zero,
             abar / dl - 0.5 + zero)
        r = ((l_III * kII - l_II * kIII) / dl, -l_III / dl, l_II / dl)
        return fs, h, r

    fsq_c, hq_c, rq_c = locating(kq_II, kq_III)
    fsp_c, hp_c, rp_c = locating(kp_II, kp_III)

    # ---- tip force: u = (across, in-plane ⊥ lever, along lever) in basis [e⊥, m, n] --------
    u = (val(c_Fq, Q), val(c_Fm, P), val(c_f, P))
    cu = {(0, 0): cov(c_Fq, c_Fq, sqq), (1, 1): cov(c_Fm, c_Fm, spp),
          (2, 2): cov(c_f, c_f, spp), (0, 1): cov(c_Fq, c_Fm, spq),
          (0, 2): cov(c_Fq, c_f, spq), (1, 2): cov(c_Fm, c_f, spp)}
    f_std = np.where(straight, np.inf, np.sqrt(cu[2, 2]))

    outside_I = d <= aI
    inside_II = d >= aII
    status |= np.where(outside_I, int(Status.SEGMENT_I_OUTSIDE_EYE), 0) \
        | np.where(inside_II, int(Status.SEGMENT_II_INSIDE_EYE), 0)
    tip_unknown = seg_bad[:, 0] | outside_I
    sclera_unknown = tip_unknown | seg_bad[:, 1] | seg_bad[:, 2] | inside_II
    observable = ~straight & (f_std <= s.axial_std_limit) & ~sclera_unknown
    obs = observable.astype(float)

    zeros = np.zeros_like(ex)
    basis = np.stack([np.stack([-ey, ex, zeros], -1),
                      np.stack([al_I * ex, al_I * ey, -rho], -1) / pn[:, None],
                      np.stack([rho * ex, rho * ey, al_I], -1) / pn[:, None]], -1)
    M = np.swapaxes(g.R_snake_base_tip, 1, 2) @ basis  # (., 3, 3): columns in T
    w = (1.0, 1.0, obs)
    tip = M[:, :, 0] * u[0][:, None] + M[:, :, 1] * u[1][:, None] \
        + M[:, :, 2] * (obs * u[2])[:, None]
    tip_var = 0.0
    for (j, k), c in cu.items():
        term = M[:, :, j] * M[:, :, k] * (w[j] * w[k] * c)[:, None]
        tip_var = tip_var + (term if j == k else 2.0 * term)

    # ---- sclera force in B ------------------------------------------------------------------
    fs_p, fs_q = val(c_sp, P), val(c_sq, Q)
    v_p, v_q, v_pq = cov(c_sp, c_sp, spp), cov(c_sq, c_sq, sqq), cov(c_sp, c_sq, spq)
    R = g.R_base_snake_base
    Mp = R[:, :, 0] * ex[:, None] + R[:, :, 1] * ey[:, None]
    Mq = -R[:, :, 0] * ey[:, None] + R[:, :, 1] * ex[:, None]
    sclera = Mp * fs_p[:, None] + Mq * fs_q[:, None]
    sclera_var = Mp ** 2 * v_p[:, None] + 2 * Mp * Mq * v_pq[:, None] + Mq ** 2 * v_q[:, None]

    # ---- contact location: weighted least squares of h = d·Fs' over both directions --------
    fq, fp = val(fsq_c, Q), val(fsp_c, P)
    hq, hp = val(hq_c, Q), val(hp_c, P)
    vq, vp, vqp = cov(rq_c, rq_c, sqq), cov(rp_c, rp_c, spp), cov(rq_c, rp_c, spq)
    nuis2 = np.where(straight, 0.0, ((d - aI) * (rho / pn) * s.axial_force_bound) ** 2)
    wp = vq / (vp + nuis2)  # weight of the in-bend direction relative to the one across
    S = fq ** 2 + wp * fp ** 2
    located = S > 1e-24  # some locating force at all (> 1e-12 N); else no depth, no overflow
    S_safe = np.where(located, S, 1.0)
    depth = (hq * fq + wp * hp * fp) / S_safe
    k1, k2 = fq / S_safe, wp * fp / S_safe
    depth_std = np.sqrt(np.maximum(k1 ** 2 * vq + 2 * k1 * k2 * vqp + k2 ** 2 * (vp + nuis2),
                                   0.0))
    loc = np.sqrt(fq ** 2 + fp ** 2 * vp / (vp + nuis2))
    depth_known = ~sclera_unknown & (loc >= s.depth_force_threshold) & located
    mismatch = depth_known & (np.abs(depth - d) > s.mismatch_sigma * depth_std)

    status |= np.where(~observable, int(Status.AXIAL_UNOBSERVABLE), 0)
    status |= np.where(~depth_known, int(Status.DEPTH_UNKNOWN), 0)
    status |= np.where(mismatch, int(Status.CONTACT_MISMATCH), 0)
    status |= np.where(tip_unknown, int(Status.TIP_UNKNOWN), 0)
    status |= np.where(sclera_unknown, int(Status.SCLERA_UNKNOWN), 0)

    def out(a, unknown=None, width=None):
        shape = (n,) if width is None else (n, width)
        a = np.broadcast_to(a, shape)
        if unknown is None:
            return np.array(a, dtype=float)
        mask = np.broadcast_to(unknown, (n,))
        return np.where(mask if width is None else mask[:, None], np.nan, a)

    contact = g.snake_base_in_base - np.where(depth_known, depth, 0.0)[:, None] \
        * R[:, :, 2]
    return {
        "tip_force_in_tip": out(tip, tip_unknown, 3),
        "tip_force_std_in_tip": out(np.sqrt(np.maximum(tip_var, 0.0)), tip_unknown, 3),
        "axial_observable": np.broadcast_to(observable, (n,)).copy(),
        "lever_direction_in_tip": out(M[:, :, 2], None, 3),
        "axial_std": out(f_std, sclera_unknown),
        "sclera_force_in_base": out(sclera, sclera_unknown, 3),
        "sclera_force_std_in_base": out(np.sqrt(np.maximum(sclera_var, 0.0)), sclera_unknown, 3),
        "insertion_depth": out(depth, ~depth_known),
        "insertion_depth_std": out(depth_std, ~depth_known),
        "locating_force": out(loc, sclera_unknown),
        "contact_point_in_base": out(contact, ~depth_known, 3),
        "kinematic_insertion_depth": out(d),
        "status": np.broadcast_to(status, (n,)).astype(np.int64),
        "bad_gratings": bad,
    }
