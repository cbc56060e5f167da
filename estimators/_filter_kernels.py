"""Per-sample kernels of the filters: the two-state PI observer, the Kalman filter with Fx as a
random-walk state and the identifiers' common low-pass (compiled by numba or interpreted,
:mod:`estimators._jit`).

Each filter keeps its whole state and its coefficients in one float64 array; the layouts are
the ``P_*`` (observer) and ``K_*`` (Kalman) indices below. A step returns the force estimate
[N], or NaN when it changed nothing and left the sample to the caller (``*_STATUS`` says why:
a NaN/Inf input the caller's policy handles, or a state that would overflow float64). The
arithmetic is the equations of ``docs/method.md`` sections 2 and 3, operation for operation in
the order the Python code had them (results bit for bit equal to it, tested).
"""

from __future__ import annotations

import math

__all__ = ["pio_step", "kalman_step", "lowpass_step", "lowpass_steady"]

# status after a step that returned NaN
ST_OK = 0.0
ST_NONFINITE = 1.0  # a NaN/Inf input: nothing changed
ST_DIVERGED = 2.0  # the new state would not be finite: nothing changed

# ---- two-state PI observer: state, then coefficients
P_X0 = 0  # state estimate x^ = [i, w]
P_X1 = 1
P_E0 = 2  # last output error e = y - x^
P_E1 = 3
P_Q = 4  # integral state q [N]
P_FX = 5  # last force estimate [N]
P_STARTED = 6  # 0 before the first sample (x^ then starts at the measurement)
P_N = 7  # samples processed
P_STATUS = 8
P_COEF = 9  # Ad (row-major), Bd, Dd, Kg (row-major), Ki, Kp: 16 values
P_AD = P_COEF  # Ad (2 x 2, row-major): discrete state matrix of x = [i, w]
P_BD = P_COEF + 4  # Bd (2,): input column of U [V]
P_DD = P_COEF + 6  # Dd (2,): column of Fx [N]
P_KG = P_COEF + 8  # Kg (2 x 2, row-major): output-error gain
P_KI = P_COEF + 12  # Ki (1 x 2): integral gain [N per unit of e, per sample]
P_KP = P_COEF + 14  # Kp (1 x 2): proportional gain [N per unit of e]
P_SIZE = P_COEF + 16

# ---- Kalman filter: z = [i, w, Fx], upper triangle of P, diagnostics, then coefficients
K_Z = 0  # 3 values
K_P = 3  # p00, p01, p02, p11, p12, p22
K_STARTED = 9
K_N = 10
K_NSKIP = 11
K_STATUS = 12
K_SKIP = 13  # policy nonfinite="skip" (1) or "raise" (0)
K_HAS_NU = 14  # an innovation was computed at the last sample (1) or not (0)
K_NU = 15  # innovation nu (2)
K_S = 17  # its covariance s00, s01, s11
K_NIS = 20
K_COEF = 21  # a00, a01, a10, a11, b0, b1, d0, d1, q0, q1, q2, r0, r1: 13 values
K_AD = K_COEF  # Ad (2 x 2, row-major): a00, a01, a10, a11
K_BD = K_COEF + 4  # Bd (2,): b0, b1 (input U [V])
K_DD = K_COEF + 6  # Dd (2,): d0, d1 (column of Fx [N])
K_QD = K_COEF + 8  # diagonal of the process noise Q: q0, q1 (i, w), q2 (Fx random walk [N^2])
K_RD = K_COEF + 11  # diagonal of the measurement noise R: r0 [A^2], r1 [(rad/s)^2]
K_SIZE = K_COEF + 13


def pio_step(u, y0, y1, s):  # pragma: no cover - compiled
    """One sample of the two-state PI observer (``docs/method.md`` section 2)::

        Fx^ = q + Kp e,  x^+ = Ad x^ + Bd U + Dd Fx^ + Kg e,  q+ = q + Ki e,  e = y - x^

    ``u`` voltage [V], ``y0, y1`` current [A] and wheel speed [rad/s]; returns Fx^ [N], or NaN
    (state unchanged, ``s[P_STATUS]`` says why).
    """
    if not (math.isfinite(u) and math.isfinite(y0) and math.isfinite(y1)):
        s[P_STATUS] = ST_NONFINITE
        return math.nan
    if s[P_STARTED] == 0.0:
        x0 = y0
        x1 = y1
    else:
        x0 = s[P_X0]
        x1 = s[P_X1]
    e0 = y0 - x0  # e = y - x^
    e1 = y1 - x1
    q = s[P_Q]
    fx = q + s[P_KP] * e0 + s[P_KP + 1] * e1  # Fx^ = q + Kp e
    # x^+ = Ad x^ + Bd U + Dd Fx^ + Kg e, row by row
    n0 = s[P_AD] * x0 + s[P_AD + 1] * x1 + s[P_BD] * u + s[P_DD] * fx + s[P_KG] * e0 + s[P_KG + 1] * e1
    n1 = s[P_AD + 2] * x0 + s[P_AD + 3] * x1 + s[P_BD + 1] * u + s[P_DD + 1] * fx + s[P_KG + 2] * e0 + s[P_KG + 3] * e1
    qn = q + s[P_KI] * e0 + s[P_KI + 1] * e1  # q+ = q + Ki e
    if not (math.isfinite(fx) and math.isfinite(n0) and math.isfinite(n1) and math.isfinite(qn)):
        s[P_STATUS] = ST_DIVERGED
        return math.nan
    s[P_X0] = n0
    s[P_X1] = n1
    s[P_E0] = e0
    s[P_E1] = e1
    s[P_Q] = qn
    s[P_FX] = fx
    s[P_STARTED] = 1.0
    s[P_N] += 1.0
    s[P_STATUS] = ST_OK
    return fx


def kalman_step(u, y0, y1, s):  # pragma: no cover - compiled
    """One sample of the Kalman filter (``docs/method.md`` section 3) on the augmented state
    ``z = [i, w, Fx]`` ([A, rad/s, N]) with ``Fx`` a random walk::

        z+ = F z + G U,  F = [[Ad, Dd], [0, 1]],  G = [Bd; 0],  y = H z + v,  H = [I 0]

    measurement update with ``y = [y0, y1]`` (Joseph form, :func:`_kalman_correct`), output
    ``Fx^ = z[2]``, time update with ``U = u`` [V] (:func:`_kalman_predict`). The first finite
    sample starts the filter at ``z = [y, Fx0]``, ``P[:2, :2] = R``. ``P`` is symmetric and kept
    as its upper triangle ``p00 .. p22`` (``s[K_P:]``).

    A NaN/Inf sample under policy "skip" has no measurement update (and no time update when
    ``u`` is not finite); under "raise" it returns NaN with ``s[K_STATUS]`` = ST_NONFINITE.
    Returns Fx^ [N], or NaN (state unchanged, ``s[K_STATUS]`` says why).
    """
    finite_u = math.isfinite(u)
    finite = finite_u and math.isfinite(y0) and math.isfinite(y1)
    if not finite and s[K_SKIP] == 0.0:
        s[K_STATUS] = ST_NONFINITE
        return math.nan
    z0 = s[K_Z]
    z1 = s[K_Z + 1]
    z2 = s[K_Z + 2]
    p00 = s[K_P]
    p01 = s[K_P + 1]
    p02 = s[K_P + 2]
    p11 = s[K_P + 3]
    p12 = s[K_P + 4]
    p22 = s[K_P + 5]
    has_nu = False
    n0 = n1 = s00 = s01 = s11 = nis = 0.0
    if not finite:
        pass
    elif s[K_STARTED] == 0.0:  # start: z[:2] = y, P[:2, :2] = R
        z0 = y0
        z1 = y1
        p00 = s[K_RD]
        p01 = 0.0
        p11 = s[K_RD + 1]
    else:
        has_nu = True
        n0 = y0 - z0  # innovation nu = y - H z
        n1 = y1 - z1
        z0, z1, z2, p00, p01, p02, p11, p12, p22, s00, s01, s11, nis = _kalman_correct(
            s, (z0, z1, z2), (p00, p01, p02, p11, p12, p22), n0, n1
        )
    fx = z2
    if finite_u:
        z0, z1, p00, p01, p02, p11, p12, p22 = _kalman_predict(s, u, (z0, z1, z2), (p00, p01, p02, p11, p12, p22))
        if not (
            math.isfinite(z0)
            and math.isfinite(z1)
            and math.isfinite(z2)
            and math.isfinite(p00)
            and math.isfinite(p11)
            and math.isfinite(p22)
            and (not has_nu or math.isfinite(nis))
        ):
            s[K_STATUS] = ST_DIVERGED
            return math.nan
    s[K_N] += 1.0
    if not finite:
        s[K_NSKIP] += 1.0
    elif s[K_STARTED] == 0.0:
        s[K_STARTED] = 1.0
    s[K_Z] = z0
    s[K_Z + 1] = z1
    s[K_Z + 2] = z2
    s[K_P] = p00
    s[K_P + 1] = p01
    s[K_P + 2] = p02
    s[K_P + 3] = p11
    s[K_P + 4] = p12
    s[K_P + 5] = p22
    if has_nu:
        s[K_HAS_NU] = 1.0
        s[K_NU] = n0
        s[K_NU + 1] = n1
        s[K_S] = s00
        s[K_S + 1] = s01
        s[K_S + 2] = s11
        s[K_NIS] = nis
    s[K_STATUS] = ST_OK
    return fx


def _kalman_correct(s, z, p, n0, n1):  # pragma: no cover - compiled
    """Measurement update for ``H = [I 0]``, ``R = diag(r0, r1)``, innovation ``nu = y - H z``::

        S = H P H^T + R = P[:2, :2] + R          (innovation covariance)
        K = P H^T S^-1 = P[:, :2] S^-1           (2 x 2 inverse in closed form)
        z <- z + K nu,   NIS = nu^T S^-1 nu
        P <- (I - K H) P (I - K H)^T + K R K^T   (Joseph form, on the upper triangle)

    Returns ``(z, P, S, NIS)`` as 13 floats."""
    z0, z1, z2 = z
    p00, p01, p02, p11, p12, p22 = p
    r0 = s[K_RD]
    r1 = s[K_RD + 1]
    s00, s01, s11 = p00 + r0, p01, p11 + r1  # S = P[:2, :2] + R
    det = s00 * s11 - s01 * s01
    i00, i01, i11 = s11 / det, -s01 / det, s00 / det  # S^-1 = adj(S) / det(S)
    k00, k01 = p00 * i00 + p01 * i01, p00 * i01 + p01 * i11  # K = P[:, :2] S^-1, row by row
    k10, k11 = p01 * i00 + p11 * i01, p01 * i01 + p11 * i11
    k20, k21 = p02 * i00 + p12 * i01, p02 * i01 + p12 * i11
    z0 += k00 * n0 + k01 * n1  # z <- z + K nu
    z1 += k10 * n0 + k11 * n1
    z2 += k20 * n0 + k21 * n1
    nis = n0 * (i00 * n0 + i01 * n1) + n1 * (i01 * n0 + i11 * n1)  # nu^T S^-1 nu
    # M = (I - K H) P (all three rows; P symmetric: p10 = p01, p20 = p02, p21 = p12)
    m00 = (1.0 - k00) * p00 - k01 * p01
    m01 = (1.0 - k00) * p01 - k01 * p11
    m02 = (1.0 - k00) * p02 - k01 * p12
    m10 = -k10 * p00 + (1.0 - k11) * p01
    m11 = -k10 * p01 + (1.0 - k11) * p11
    m12 = -k10 * p02 + (1.0 - k11) * p12
    m20 = -k20 * p00 - k21 * p01 + p02
    m21 = -k20 * p01 - k21 * p11 + p12
    m22 = -k20 * p02 - k21 * p12 + p22
    # P <- M (I - K H)^T + K R K^T, upper triangle
    p00, p01, p02, p11, p12, p22 = (
        m00 * (1.0 - k00) - m01 * k01 + r0 * k00 * k00 + r1 * k01 * k01,
        -m00 * k10 + m01 * (1.0 - k11) + r0 * k00 * k10 + r1 * k01 * k11,
        -m00 * k20 - m01 * k21 + m02 + r0 * k00 * k20 + r1 * k01 * k21,
        -m10 * k10 + m11 * (1.0 - k11) + r0 * k10 * k10 + r1 * k11 * k11,
        -m10 * k20 - m11 * k21 + m12 + r0 * k10 * k20 + r1 * k11 * k21,
        -m20 * k20 - m21 * k21 + m22 + r0 * k20 * k20 + r1 * k21 * k21,
    )
    return z0, z1, z2, p00, p01, p02, p11, p12, p22, s00, s01, s11, nis


def _kalman_predict(s, u, z, p):  # pragma: no cover - compiled
    """Time update with ``F = [[Ad, Dd], [0, 1]]``, ``G = [Bd; 0]``, ``Q = diag(q0, q1, q2)``::

        z <- F z + G U                 (z2 = Fx^ unchanged: a random walk)
        P <- F P F^T + Q = T F^T + Q,  T = F P (its first two rows; row 2 of F P is P[2])

    on the upper triangle; returns ``(z0, z1, P)``."""
    a00, a01, a10, a11 = s[K_AD], s[K_AD + 1], s[K_AD + 2], s[K_AD + 3]
    b0, b1, d0, d1 = s[K_BD], s[K_BD + 1], s[K_DD], s[K_DD + 1]
    q0, q1, q2 = s[K_QD], s[K_QD + 1], s[K_QD + 2]
    z0, z1, z2 = z
    p00, p01, p02, p11, p12, p22 = p
    # z[:2] <- Ad z[:2] + Dd z2 + Bd U
    z0, z1 = a00 * z0 + a01 * z1 + d0 * z2 + b0 * u, a10 * z0 + a11 * z1 + d1 * z2 + b1 * u
    # T = (F P)[:2]: t_rj = sum_k F[r, k] P[k, j]
    t00 = a00 * p00 + a01 * p01 + d0 * p02
    t01 = a00 * p01 + a01 * p11 + d0 * p12
    t02 = a00 * p02 + a01 * p12 + d0 * p22
    t10 = a10 * p00 + a11 * p01 + d1 * p02
    t11 = a10 * p01 + a11 * p11 + d1 * p12
    t12 = a10 * p02 + a11 * p12 + d1 * p22
    # P = T F^T + Q: (F P F^T)[r, 2] = T[r, 2] and (F P F^T)[2, 2] = p22 (row 2 of F is e_2)
    return (
        z0,
        z1,
        t00 * a00 + t01 * a01 + t02 * d0 + q0,
        t00 * a10 + t01 * a11 + t02 * d1,
        t02,
        t10 * a10 + t11 * a11 + t12 * d1 + q1,
        t12,
        p22 + q2,
    )


# ---- common low-pass (prefilter): coefficients, then the two states of every channel
L_B0 = 0
L_B1 = 1
L_B2 = 2
L_A1 = 3
L_A2 = 4
L_STATE = 5  # s1 (channels), then s2 (channels)


def lowpass_step(x, out, st):  # pragma: no cover - compiled
    """One sample of the second-order low-pass on every channel (transposed direct form II,
    ``docs/method.md`` section 5c): ``y = b0 x + s1``, ``s1 = b1 x - a1 y + s2``,
    ``s2 = b2 x - a2 y``. ``out`` may be ``x``."""
    ch = x.shape[0]
    b0, b1, b2, a1, a2 = st[L_B0], st[L_B1], st[L_B2], st[L_A1], st[L_A2]
    for c in range(ch):
        xc = x[c]
        s1 = L_STATE + c
        s2 = L_STATE + ch + c
        yc = b0 * xc + st[s1]
        st[s1] = b1 * xc - a1 * yc + st[s2]
        st[s2] = b2 * xc - a2 * yc
        out[c] = yc


def lowpass_steady(x, st):  # pragma: no cover - compiled
    """The state of signals constant at ``x`` (unit DC gain: the output starts there):
    ``s1 = (1 - b0) x``, ``s2 = (b2 - a2) x``."""
    ch = x.shape[0]
    for c in range(ch):
        st[L_STATE + c] = x[c] * (1.0 - st[L_B0])
        st[L_STATE + ch + c] = x[c] * (st[L_B2] - st[L_A2])


KERNELS = ("pio_step", "kalman_step", "_kalman_correct", "_kalman_predict", "lowpass_step", "lowpass_steady")


def signatures(nt) -> dict:
    """Signatures of the kernels called from Python (compiled eagerly)."""
    f8 = nt.float64
    f8c = nt.float64[::1]
    return {
        "pio_step": f8(f8, f8, f8, f8c),
        "kalman_step": f8(f8, f8, f8, f8c),
        "lowpass_step": nt.void(f8c, f8c, f8c),
        "lowpass_steady": nt.void(f8c, f8c),
    }
