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

The math is written on components (:mod:`sheris.force.ops`): it runs on Python floats for one
sample and on arrays over a chunk of samples, with the same results bit for bit.
"""

from __future__ import annotations

import numpy as np

from .geometry import Columns
from .ops import Ops, matTmul3
from .params import GRATINGS, SEGMENT_GRATINGS, Calibration, SensorParams
from .status import Status, grating_faults

#: A tip this close to the shaft axis (m) is a straight snake: no in-bend direction.
RHO_EPS = 1e-12

#: Outputs of :func:`solve`, in the order of ``ForceEstimate``'s fields.
FIELDS = ("tip_force_in_tip", "tip_force_std_in_tip", "axial_observable",
          "lever_direction_in_tip", "axial_std", "sclera_force_in_base",
          "sclera_force_std_in_base", "insertion_depth", "insertion_depth_std",
          "locating_force", "contact_point_in_base", "kinematic_insertion_depth", "status",
          "bad_gratings")
#: Per field, which of solve's conditions (tip, sclera, depth unknown) makes it NaN.
UNKNOWN_WHEN = (0, 0, None, None, 1, 1, 1, 2, 2, 1, 2, None, None, None)



_DRIFT, _SEGMENT_I_OUTSIDE, _SEGMENT_II_INSIDE = (
    int(Status.DRIFT), int(Status.SEGMENT_I_OUTSIDE_EYE), int(Status.SEGMENT_II_INSIDE_EYE))
_AXIAL_UNOBSERVABLE, _DEPTH_UNKNOWN, _CONTACT_MISMATCH, _TIP_UNKNOWN, _SCLERA_UNKNOWN = (
    int(Status.AXIAL_UNOBSERVABLE), int(Status.DEPTH_UNKNOWN), int(Status.CONTACT_MISMATCH),
    int(Status.TIP_UNKNOWN), int(Status.SCLERA_UNKNOWN))
_INCONSISTENT = int(Status.INCONSISTENT)
#: Round-off allowance of the residual test, relative to the terms it subtracts (a noise-free
#: model's std is ~0, see SIGMA_FLOOR: exact data must not look inconsistent).
RESIDUAL_ROUNDOFF = 1e-9


class ReadoutModel:
    """Frozen numbers the estimator uses: readout matrix and unit noise covariances (arrays,
    and as floats for the math of :func:`solve`)."""

    def __init__(self, params: SensorParams, calibration: Calibration, lever_I: float,
                 zero_is_dead: bool = False):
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
        # floats for solve(): W's nonzero blocks (segment j: 3 gratings x 2), covariances
        self.W_blocks = [W[list(idx), 2 * j:2 * j + 2].tolist()
                         for j, idx in enumerate(SEGMENT_GRATINGS)]
        self.cov_entries = [(C[0][0], C[0][1], C[1][1]) for C in self.unit_cov.tolist()]
        self.bias = calibration.bias.tolist()
        self.a_floats = self.a.tolist()
        self.saturation = float(params.saturation)
        # with a noise model a live grating never reads an exact 0.0: that is a dead one
        self.zero_is_dead = zero_is_dead
        aI, aII, aIII = self.a_floats
        dl = aIII - aII
        abar = 0.5 * (aII + aIII)
        # constants of the coefficient triples (see solve)
        self.lever_constants = (dl, abar, aII - aI, aIII - aI, -(aII - aI), -1.0 / dl,
                                1.0 / dl, -abar / dl - 0.5, abar / dl - 0.5)


def solve(ops: Ops, m: ReadoutModel, x, g: Columns, sigma: float, dead):
    """The closed form for 9 shift components ``x`` (floats of one sample, or (n,) arrays of a
    chunk), geometry columns ``g`` (floats: one configuration for all; or (n,) arrays) and the
    9 known-dead flags. Returns ``(values, unknown)``: the outputs in :data:`FIELDS` order
    (numbers, or tuples of components) before the NaN of unknown ones, and the three
    conditions of :data:`UNKNOWN_WHEN` (tip, sclera force, depth unknown).

    Written out for speed on floats: linear combinations of the three segments' readings term
    by term (segment I, II, III); status bits set as ``FLAG * condition`` (an int times a bool
    or a bool array), conditions negated as ``c ^ True`` (see :mod:`sheris.force.ops`)."""
    s = m.settings
    where, sqrt, maximum = ops.where, ops.sqrt, ops.maximum
    # ---- grating faults, common mode, readings -----------------------------------------------
    bad, status = grating_faults(ops, x, m.saturation, dead, m.zero_is_dead)
    # a faulty grating reads zero (its outputs are NaN below): no NaN in the math
    x = ops.differences(x, m.bias, bad)
    # interrogator order is fibre by fibre: grating k of segment j is shift 3k + j
    xI0, xII0, xIII0, xI1, xII1, xIII1, xI2, xII2, xIII2 = x
    bI = bad[0] | bad[3] | bad[6]
    bII = bad[1] | bad[4] | bad[7]
    bIII = bad[2] | bad[5] | bad[8]
    # a segment's common mode (temperature, axial strain); a faulty grating leaves it unknown,
    # not drifting
    third, limit = 1.0 / 3.0, s.drift_limit
    drift = (abs(xI0 * third + xI1 * third + xI2 * third) > limit) & (bI ^ True) \
        | (abs(xII0 * third + xII1 * third + xII2 * third) > limit) & (bII ^ True) \
        | (abs(xIII0 * third + xIII1 * third + xIII2 * third) > limit) & (bIII ^ True)
    status = status | _DRIFT * drift
    # y_I, y_II, y_III as (along x_S, along y_S) pairs: each segment's three gratings @ W
    (w00, w01), (w10, w11), (w20, w21) = m.W_blocks[0]
    yI0, yI1 = xI0 * w00 + xI1 * w10 + xI2 * w20, xI0 * w01 + xI1 * w11 + xI2 * w21
    (w00, w01), (w10, w11), (w20, w21) = m.W_blocks[1]
    yII0, yII1 = xII0 * w00 + xII1 * w10 + xII2 * w20, xII0 * w01 + xII1 * w11 + xII2 * w21
    (w00, w01), (w10, w11), (w20, w21) = m.W_blocks[2]
    yIII0 = xIII0 * w00 + xIII1 * w10 + xIII2 * w20
    yIII1 = xIII0 * w01 + xIII1 * w11 + xIII2 * w21

    # ---- geometry: lateral basis e (toward the tip's offset), e⊥; levers --------------------
    aI, aII, aIII = m.a_floats
    dl, abar, da_II, da_III, neg_da_II, n_inv_dl, inv_dl, h1, h2 = m.lever_constants
    (p0, p1, p2), R_st, R_bs, origin, d = g
    rho = ops.hypot(p0, p1)
    straight = rho < RHO_EPS
    rho_safe = where(straight, 1.0, rho)
    ex = where(straight, 1.0, p0 / rho_safe)
    ey = where(straight, 0.0, p1 / rho_safe)
    al_I, al_II, al_III = p2 + aI, p2 + aII, p2 + aIII
    rho2 = rho * rho
    pn2 = al_I * al_I + rho2
    pn = sqrt(pn2)
    nu = where(straight, 1.0, rho / pn)
    kq_II, kq_III = al_II / al_I, al_III / al_I                     # across the bend
    kp_II, kp_III = (al_II * al_I + rho2) / pn2, (al_III * al_I + rho2) / pn2  # in it
    l_II, l_III = aII - d, aIII - d
    D = -dl * (d - aI)
    D = where(D == 0.0, 1.0, D)

    # readings along e (P) and e⊥ (Q), per segment, and their unit-noise covariances
    ney = -ey
    P0, P1, P2 = ex * yI0 + ey * yI1, ex * yII0 + ey * yII1, ex * yIII0 + ey * yIII1
    Q0, Q1, Q2 = ney * yI0 + ex * yI1, ney * yII0 + ex * yII1, ney * yIII0 + ex * yIII1
    ex2, ey2, exy, exy2 = ex * ex, ey * ey, ex * ey, 2 * ex * ey
    cos2 = ex2 - ey2

    # (s_PP, s_QQ, s_PQ) per segment from its covariance of (along x_S, along y_S)
    (C00, C01, C11), (D00, D01, D11), (E00, E01, E11) = m.cov_entries
    spp0, sqq0 = ex2 * C00 + exy2 * C01 + ey2 * C11, ey2 * C00 - exy2 * C01 + ex2 * C11
    spp1, sqq1 = ex2 * D00 + exy2 * D01 + ey2 * D11, ey2 * D00 - exy2 * D01 + ex2 * D11
    spp2, sqq2 = ex2 * E00 + exy2 * E01 + ey2 * E11, ey2 * E00 - exy2 * E01 + ex2 * E11
    spq0 = exy * (C11 - C00) + cos2 * C01
    spq1 = exy * (D11 - D00) + cos2 * D01
    spq2 = exy * (E11 - E00) + cos2 * E01
    var0 = sigma ** 2

    # ---- coefficient triples on (segment I, II, III) readings --------------------------------
    # tip across the bend: (1/al_I, 0, 0) on Q; in the bend plane ⊥ lever: (1/pn, 0, 0) on P
    inv_al, inv_pn = 1.0 / al_I, 1.0 / pn
    # tip along the lever (f0, f1, f2) on P
    g_p = l_III * kp_II - l_II * kp_III
    f0, f1, f2 = g_p / D / nu, -l_III / D / nu, l_II / D / nu
    # sclera in the bend plane on P, across it on Q
    sp0, sp1, sp2 = (da_II * kp_III - da_III * kp_II) / D, da_III / D, neg_da_II / D
    sq0, sq1, sq2 = -1.0 / al_I, n_inv_dl, inv_dl
    # locating: the seed's slope Fs' = Δτ/Δl (fs), h = d·Fs' (h) and the residual r = h - d·Fs'
    # at the kinematic d (its noise sets the weights), across (q) and in (p) the bend
    dk_q, dk_p = kq_II - kq_III, kp_II - kp_III
    fs_q0, fs_p0 = dk_q / dl, dk_p / dl
    h_q0 = abar * dk_q / dl + 0.5 * (kq_II + kq_III)
    h_p0 = abar * dk_p / dl + 0.5 * (kp_II + kp_III)
    r_q0, r_p0 = (l_III * kq_II - l_II * kq_III) / dl, g_p / dl
    r1, r2 = -l_III / dl, l_II / dl
    r11, r22 = r1 * r1, r2 * r2

    # ---- tip force: u = (across, in-plane ⊥ lever, along lever) in basis [e⊥, m, n] --------
    u0, u1, u2 = inv_al * Q0, inv_pn * P0, f0 * P0 + f1 * P1 + f2 * P2
    cu00 = var0 * (inv_al * inv_al * sqq0)
    cu11 = var0 * (inv_pn * inv_pn * spp0)
    cu22 = var0 * (f0 * f0 * spp0 + f1 * f1 * spp1 + f2 * f2 * spp2)
    cu01 = var0 * (inv_al * inv_pn * spq0)
    cu02 = var0 * (inv_al * f0 * spq0)
    cu12 = var0 * (inv_pn * f0 * spp0)
    f_std = where(straight, np.inf, sqrt(cu22))

    outside_I = d <= aI
    inside_II = d >= aII
    status = status | (_SEGMENT_I_OUTSIDE * outside_I | _SEGMENT_II_INSIDE * inside_II)
    tip_unknown = bI | outside_I
    sclera_unknown = tip_unknown | bII | bIII | inside_II
    observable = (straight ^ True) & (f_std <= s.axial_std_limit) & (sclera_unknown ^ True)
    obs = 1.0 * observable

    # the basis [e⊥, m, n] in S (columns), then in T: M = R_STᵀ basis
    basis = ((ney, al_I * ex / pn, rho * ex / pn), (ex, al_I * ey / pn, rho * ey / pn),
             (0.0, -rho / pn, al_I / pn))
    M = matTmul3(R_st, basis)
    ou2 = obs * u2
    wc22, wc02, wc12 = obs * obs * cu22, obs * cu02, obs * cu12

    (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = M  # rows: x_T, y_T, z_T of e⊥, m, n
    t0, t1, t2 = a0 * u0 + a1 * u1 + a2 * ou2, b0 * u0 + b1 * u1 + b2 * ou2, \
        c0 * u0 + c1 * u1 + c2 * ou2
    tv0 = a0 * a0 * cu00 + a1 * a1 * cu11 + a2 * a2 * wc22 + 2.0 * (a0 * a1 * cu01) \
        + 2.0 * (a0 * a2 * wc02) + 2.0 * (a1 * a2 * wc12)
    tv1 = b0 * b0 * cu00 + b1 * b1 * cu11 + b2 * b2 * wc22 + 2.0 * (b0 * b1 * cu01) \
        + 2.0 * (b0 * b2 * wc02) + 2.0 * (b1 * b2 * wc12)
    tv2 = c0 * c0 * cu00 + c1 * c1 * cu11 + c2 * c2 * wc22 + 2.0 * (c0 * c1 * cu01) \
        + 2.0 * (c0 * c2 * wc02) + 2.0 * (c1 * c2 * wc12)

    # ---- sclera force in B ------------------------------------------------------------------
    fs_p = sp0 * P0 + sp1 * P1 + sp2 * P2
    fs_q = sq0 * Q0 + sq1 * Q1 + sq2 * Q2
    v_p = var0 * (sp0 * sp0 * spp0 + sp1 * sp1 * spp1 + sp2 * sp2 * spp2)
    v_q = var0 * (sq0 * sq0 * sqq0 + sq1 * sq1 * sqq1 + sq2 * sq2 * sqq2)
    v_pq = var0 * (sp0 * sq0 * spq0 + sp1 * sq1 * spq1 + sp2 * sq2 * spq2)

    # rows of [e, e⊥] in B: R_BS (e_x, e_y, 0) and R_BS (-e_y, e_x, 0)
    (R00, R01, R02), (R10, R11, R12), (R20, R21, R22) = R_bs
    mp0, mp1, mp2 = R00 * ex + R01 * ey, R10 * ex + R11 * ey, R20 * ex + R21 * ey
    mq0, mq1, mq2 = R00 * ney + R01 * ex, R10 * ney + R11 * ex, R20 * ney + R21 * ex
    s0, s1, s2 = mp0 * fs_p + mq0 * fs_q, mp1 * fs_p + mq1 * fs_q, mp2 * fs_p + mq2 * fs_q
    sv0 = mp0 * mp0 * v_p + 2 * mp0 * mq0 * v_pq + mq0 * mq0 * v_q
    sv1 = mp1 * mp1 * v_p + 2 * mp1 * mq1 * v_pq + mq1 * mq1 * v_q
    sv2 = mp2 * mp2 * v_p + 2 * mp2 * mq2 * v_pq + mq2 * mq2 * v_q

    # ---- contact location: weighted least squares of h = d·Fs' over both directions --------
    fq = fs_q0 * Q0 + n_inv_dl * Q1 + inv_dl * Q2
    fp = fs_p0 * P0 + n_inv_dl * P1 + inv_dl * P2
    hq = h_q0 * Q0 + h1 * Q1 + h2 * Q2
    hp = h_p0 * P0 + h1 * P1 + h2 * P2
    vq = var0 * (r_q0 * r_q0 * sqq0 + r11 * sqq1 + r22 * sqq2)
    vp = var0 * (r_p0 * r_p0 * spp0 + r11 * spp1 + r22 * spp2)
    vqp = var0 * (r_q0 * r_p0 * spq0 + r11 * spq1 + r22 * spq2)
    lever_share = (d - aI) * (rho / pn) * s.axial_force_bound
    nuis2 = where(straight, 0.0, lever_share * lever_share)
    vpn = vp + nuis2
    wp = vq / vpn  # weight of the in-bend direction relative to the one across
    fq2, fp2 = fq * fq, fp * fp
    S = fq2 + wp * fp2
    located = S > 1e-24  # some locating force at all (> 1e-12 N); else no depth, no overflow
    S_safe = where(located, S, 1.0)
    depth = (hq * fq + wp * hp * fp) / S_safe
    k1, k2 = fq / S_safe, wp * fp / S_safe
    depth_std = sqrt(maximum(k1 * k1 * vq + 2 * k1 * k2 * vqp + k2 * k2 * vpn, 0.0))
    loc = sqrt(fq2 + fp2 * vp / vpn)
    depth_known = (sclera_unknown ^ True) & (loc >= s.depth_force_threshold) & located
    depth_unknown = depth_known ^ True
    mismatch = depth_known & (abs(depth - d) > s.mismatch_sigma * depth_std)
    # the one redundant equation (two for a straight snake): at the kinematic d the moments
    # across the bend must fit h = d·Fs' (r = hq - d fq, std sqrt(vq)); in the bend plane the
    # unobserved f absorbs it, unless the snake is straight (f makes no moment there). Judged
    # whatever the locating force (the depth test above needs 5 mN), so a faulty grating that
    # breaks the model is seen in one sample wherever it shows across the bend.
    k_sigma = s.mismatch_sigma
    r_q, r_p = hq - d * fq, hp - d * fp
    off_q = abs(r_q) > k_sigma * sqrt(vq) + RESIDUAL_ROUNDOFF * (abs(hq) + abs(d * fq))
    off_p = straight & (abs(r_p) > k_sigma * sqrt(vp) + RESIDUAL_ROUNDOFF * (abs(hp)
                                                                            + abs(d * fp)))
    inconsistent = (sclera_unknown ^ True) & (off_q | off_p)

    status = status | _AXIAL_UNOBSERVABLE * (observable ^ True) | _DEPTH_UNKNOWN * depth_unknown \
        | _CONTACT_MISMATCH * mismatch | _TIP_UNKNOWN * tip_unknown \
        | _SCLERA_UNKNOWN * sclera_unknown | _INCONSISTENT * inconsistent

    shown = where(depth_known, depth, 0.0)
    o0, o1, o2 = origin
    contact = (o0 - shown * R02, o1 - shown * R12, o2 - shown * R22)
    tip_std = (sqrt(maximum(tv0, 0.0)), sqrt(maximum(tv1, 0.0)), sqrt(maximum(tv2, 0.0)))
    sclera_std = (sqrt(maximum(sv0, 0.0)), sqrt(maximum(sv1, 0.0)), sqrt(maximum(sv2, 0.0)))
    return ((t0, t1, t2), tip_std, observable, (a2, b2, c2), f_std, (s0, s1, s2), sclera_std,
            depth, depth_std, loc, contact, d, status, bad), \
        (tip_unknown, sclera_unknown, depth_unknown)
