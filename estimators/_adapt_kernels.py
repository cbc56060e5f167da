"""Kernels of the online estimator (mode 3, :class:`estimators.pipeline.IdentifiedFxEstimator`):
one sample through the observer, the pairing of ``Fx^`` with the previous sample and the
identifier, and the test and adoption of a new model (compiled by numba or interpreted,
:mod:`estimators._jit`).

State ``ms`` (float64, the ``M_*`` indices): the previous sample, the identifier's code of the
last sample, the acceptance buffer's position and count, the fixed parts of the model update
(inverse output scales, spectral-radius bound, ``Ts``, the offline mechanical equation and
continuous force vector, the pole-placement coefficients), the figures of the last rejection,
the error-system matrix ``Ae`` of the last design, then the buffer of recent aligned samples
``[U, Fx^, i, w, i+, w+]`` (one row of 6 per sample). The observer keeps its own array
(:func:`estimators._filter_kernels.pio_step`, coefficients from ``P_COEF``).

The electrically adapted PIO (:class:`estimators.electrical_adapt.ElectricalAdaptFxEstimator`)
has its own per-sample kernel (:func:`electrical_sample`, state ``es``, the ``E_*`` indices): the
observer step, the forgetting least squares of the winding resistance (and optionally the
back-EMF constant) from the electrical equation, and the rebuilt model given to the observer
with the same pole placement.

The model update of a candidate (:func:`take_candidate`) is the equations of
``docs/method.md`` (mode 3) for two states in closed form: the 2x2 eigenvalues and matrix
functions (``f(A) = f(l1) I + f[l1, l2] (A - l1 I)``), the zero-order hold by the exponential of
the augmented matrix (scaling and squaring of its Taylor series; these three in
:mod:`estimators._lin2_kernels`), the one-step prediction test and the observer's pole
placement (``estimators.observer``) with its Lyapunov equation solved in Kronecker form.
"""

from __future__ import annotations

import math

import numpy as np

from ._filter_kernels import P_COEF, pio_step
from ._lin2_kernels import ACCEPTED, continuous2, eig2, zoh2

# the other statuses of continuous2, read here by the callers
from ._lin2_kernels import DEFECTIVE as DEFECTIVE
from ._lin2_kernels import NO_LOG as NO_LOG
from ._online_kernels import regression_sample, subspace_sample
from ._rec_state import EXTRACT, I_SINCE_EXTRACT, I_STRUCT
from ._rec_state import OK as EXTRACTED
from ._regression_kernels import MODEL
from ._regression_kernels import views as regression_views
from ._structured_kernels import extract_structured

__all__ = ["mode3_sample", "take_candidate", "physical_states", "electrical_sample"]

M_PREV = 0  # previous sample U, i, w
M_HAS_PREV = 3  # the previous sample is there (finite) (1) or not (0)
M_CODE = 4  # identifier code of the last sample (0: nothing to do)
M_POS = 5  # next buffer row
M_COUNT = 6  # rows filled
M_CAP = 7  # rows of the buffer (accept_samples)
M_INV_SY = 8  # 1/s_i, 1/s_w
M_RHO_MAX = 10  # online models need a spectral radius below this
M_TS = 11
M_MECH = 12  # offline continuous mechanical row of A_c (2), then its voltage entry
M_MECH_BU = 14
M_DC = 15  # continuous force input vector (2)
M_PHI1 = 17  # pole placement: p1 + p2 - 1, (1 - p1)(1 - p2), p3, Kp factor (0: classic)
M_KAPPA = 18
M_P3 = 19
M_KP_SCALE = 20
M_INFO = 21  # figures of the last rejection (2)
M_AE = 23  # error-system matrix of the last design (3x3, row-major)
M_SCALES = 32  # the identifier's signal scales s_U, s_Fx, s_i, s_w
M_MODEL = 36  # the last model the identifier formed in the kernel (scaled): A, then B (2x2 each)
M_EXTRACT = 44  # status of a failed structured extraction in the kernel, then its figure
M_EXINFO = 45
M_CAND = 46  # take_candidate's status for the model at M_MODEL
M_REGRESSION = 47  # the identifier is a regression (1) or a subspace identifier (0)
M_BUF = 48
N_MS = M_BUF  # plus 6 per buffer row

# codes in ms[M_CODE] besides the identifier's own (0, 1: nothing to do)
TAKEN = 10  # the identifier formed a model in the kernel (M_MODEL), tested (M_CAND)
NOT_EXTRACTED = 11  # the structured extraction in the kernel failed (M_EXTRACT, M_EXINFO)

# take_candidate's status
# ACCEPTED = 0, NO_LOG = 2, DEFECTIVE = 3: those of continuous2 (estimators._lin2_kernels)
NAN_MODEL = 1  # the identified model contains NaN/Inf
NAN_NEW = 4  # the re-discretised model contains NaN/Inf
UNSTABLE = 5  # spectral radius (M_INFO) not below the bound
FEW_SAMPLES = 6  # the acceptance buffer is not full
COST = 7  # prediction cost M_INFO[0] above the current model's M_INFO[1]
DESIGN_NO_FORCE = 8  # Dd has no wheel-speed component
DESIGN_UNSTABLE = 9  # the error system (M_AE) is not stable
NAN_IDENTIFIED = 10  # the identifier's (scaled) model contains NaN/Inf
C_SINGULAR = 11  # its C is singular or worse conditioned than C_COND_LIMIT (M_INFO: cond)

# the limit of StateSpaceModel.to_physical (2-norm condition of C)
C_COND_LIMIT = 1e8


def mode3_sample(U, i, w, ms, s, os, lp, ida, idi):  # pragma: no cover - compiled
    """One sample: observer step, then ``[U, Fx^] -> [i, w]`` of the previous sample into the
    buffer and the identifier (state ``ida``, ``idi``: a subspace identifier's ``fa, ia``, or,
    with ``ms[M_REGRESSION]`` set, a regression's ``ra, ri``), a model the identifier forms
    there (structured extraction, regression) tested at once. Returns Fx^ (NaN: the
    observer's caller decides); ``ms[M_CODE]`` the code for the caller."""
    fx = pio_step(U, i, w, s)
    ms[M_CODE] = 0.0
    if fx == fx:
        pu, pi, pw = ms[M_PREV], ms[M_PREV + 1], ms[M_PREV + 2]
        if _pair(U, i, w, fx, ms):
            if ms[M_REGRESSION] != 0.0:
                code = regression_sample(pu, fx, pi, pw, os, lp, ida, idi)
                if code == MODEL:
                    theta = regression_views(ida, idi).Theta
                    code = _test_scaled(theta[:, :2], theta[:, 2:], ms, s)
            else:
                code = subspace_sample(pu, fx, pi, pw, os, lp, ida, idi)
                if code == EXTRACT and idi[I_STRUCT] != 0:
                    code = _extract_and_test(ms, s, ida, idi)
            ms[M_CODE] = code
    return fx


def _extract_and_test(ms, s, fa, ia):  # pragma: no cover - compiled
    """The structured extraction the identifier's schedule asked for (what
    :meth:`estimators.recursive.RecursiveN4SID._extract` runs) and, extracted, the test of the
    model (:func:`_test_scaled`); returns the code TAKEN or NOT_EXTRACTED."""
    ia[I_SINCE_EXTRACT] = 0
    status, A, B, info = extract_structured(fa, ia)
    if status != EXTRACTED:
        ms[M_EXTRACT] = status
        ms[M_EXINFO] = info
        return NOT_EXTRACTED
    return _test_scaled(A, B, ms, s)


def _test_scaled(A, B, ms, s):  # pragma: no cover - compiled
    """The identifier's new model on scaled signals (``A``, ``B`` 2x2, every state measured)
    into ``ms[M_MODEL:]``, in physical units (:func:`physical_states`) through
    :func:`take_candidate` (status to ``ms[M_CAND]``); returns TAKEN."""
    for r in range(2):
        for k in range(2):
            ms[M_MODEL + 2 * r + k] = A[r, k]
            ms[M_MODEL + 4 + 2 * r + k] = B[r, k]
    Ap = np.empty((2, 2))
    Bp = np.empty((2, 2))
    if physical_states(A, B, ms[M_SCALES : M_SCALES + 4], Ap, Bp):
        ms[M_CAND] = take_candidate(Ap, Bp, ms, s)
    else:
        ms[M_CAND] = NAN_IDENTIFIED
    return TAKEN


def _pair(U, i, w, fx, ms):  # pragma: no cover - compiled
    """Keep ``(U, i, w)`` as the previous sample; with one before, its row ``[U, Fx^, i, w]``
    and the new ``[i, w]`` into the buffer (True). ``Fx^[t]``, computed from ``y[t]``, estimates
    the force over the previous sample."""
    had = ms[M_HAS_PREV] != 0.0
    if had:
        r = M_BUF + 6 * int(ms[M_POS])
        ms[r] = ms[M_PREV]
        ms[r + 1] = fx
        ms[r + 2] = ms[M_PREV + 1]
        ms[r + 3] = ms[M_PREV + 2]
        ms[r + 4] = i
        ms[r + 5] = w
        cap = ms[M_CAP]
        ms[M_POS] = (ms[M_POS] + 1.0) % cap
        ms[M_COUNT] = min(ms[M_COUNT] + 1.0, cap)
    ms[M_PREV] = U
    ms[M_PREV + 1] = i
    ms[M_PREV + 2] = w
    ms[M_HAS_PREV] = 1.0
    return had


# ------------------------------------------------------------------ the candidate model
def physical_states(A, B, scales, Ap, Bp):  # pragma: no cover - compiled
    """A model identified on scaled signals with every state measured (``C = I``) in physical
    units: ``Ap = A (s_y,r / s_y,k)``, ``Bp = B (s_y,r / s_u,k)`` elementwise, ``scales = (s_u,
    s_y)``; False (nothing written) when ``A`` or ``B`` is not finite."""
    n, m = B.shape
    for r in range(n):
        for k in range(n):
            if not math.isfinite(A[r, k]):
                return False
        for k in range(m):
            if not math.isfinite(B[r, k]):
                return False
    for r in range(n):
        sr = scales[m + r]
        for k in range(n):
            Ap[r, k] = A[r, k] * (sr / scales[m + k])
        for k in range(m):
            Bp[r, k] = B[r, k] * (sr / scales[k])
    return True


def take_subspace_candidate(A, B, C, ms, s):  # pragma: no cover - compiled
    """:func:`take_candidate` of a model identified on scaled signals in other coordinates
    (the subspace extraction): in physical units and coordinates first, as
    :meth:`estimators.pipeline.OnlineIdentifier.model_physical` (``C_u = diag(s_y) C``,
    ``B_u = B diag(s_u)^-1``, then ``A_p = C_u A C_u^-1``, ``B_p = C_u B_u``); C_SINGULAR when
    ``C_u`` is singular or its 2-norm condition number exceeds C_COND_LIMIT."""
    sc = ms[M_SCALES : M_SCALES + 4]
    Bu = np.empty((2, 2))
    Cu = np.empty((2, 2))
    for r in range(2):
        for k in range(2):
            Bu[r, k] = B[r, k] / sc[k]
            Cu[r, k] = C[r, k] * sc[2 + r]
    a, b, c, d = Cu[0, 0], Cu[0, 1], Cu[1, 0], Cu[1, 1]
    det = a * d - b * c
    fro = a * a + b * b + c * c + d * d
    ad = abs(det)
    # singular values: s1^2 + s2^2 = |C|_F^2, s1 s2 = |det C|; cond = s1 / s2 = s1^2 / |det|
    s1sq = 0.5 * (fro + math.sqrt(max(fro - 2.0 * ad, 0.0)) * math.sqrt(fro + 2.0 * ad))
    cond = s1sq / ad if ad > 0.0 else math.inf
    if not (math.isfinite(cond) and cond <= C_COND_LIMIT):
        ms[M_INFO] = cond
        return C_SINGULAR
    Ti = np.empty((2, 2))
    Ti[0, 0] = d / det
    Ti[0, 1] = -b / det
    Ti[1, 0] = -c / det
    Ti[1, 1] = a / det
    CA = np.empty((2, 2))
    Ap = np.empty((2, 2))
    Bp = np.empty((2, 2))
    for r in range(2):
        for k in range(2):
            CA[r, k] = Cu[r, 0] * A[0, k] + Cu[r, 1] * A[1, k]
            Bp[r, k] = Cu[r, 0] * Bu[0, k] + Cu[r, 1] * Bu[1, k]
    for r in range(2):
        for k in range(2):
            Ap[r, k] = CA[r, 0] * Ti[0, k] + CA[r, 1] * Ti[1, k]
    return take_candidate(Ap, Bp, ms, s)


def take_candidate(A, B, ms, s):  # pragma: no cover - compiled
    """A new online model ``A`` (2, 2), ``B = [B_U, B_Fx]`` (2, 2) in physical coordinates:
    its continuous electrical equation with the offline mechanical equation and force vector,
    discretised again, tested (finite, stable, one-step prediction cost not above the current
    model's on the buffer) and, passed, taken by the observer (new gains into ``s``). Returns
    the status (module constants); figures of a rejection in ``ms[M_INFO:]``."""
    for r in range(2):
        for c in range(2):
            if not (math.isfinite(A[r, c]) and math.isfinite(B[r, c])):
                return NAN_MODEL
    Ts = ms[M_TS]
    Ac = np.empty((2, 2))
    bc = np.empty(2)
    status = continuous2(A, B[:, 0].copy(), Ts, Ac, bc)
    if status != ACCEPTED:
        return status
    Ac[1, 0] = ms[M_MECH]
    Ac[1, 1] = ms[M_MECH + 1]
    Bc = np.empty((2, 2))
    Bc[0, 0] = bc[0]
    Bc[1, 0] = ms[M_MECH_BU]
    Bc[0, 1] = ms[M_DC]
    Bc[1, 1] = ms[M_DC + 1]
    An = np.empty((2, 2))
    BD = np.empty((2, 2))
    zoh2(Ac, Bc, Ts, An, BD)
    for r in range(2):
        for c in range(2):
            if not (math.isfinite(An[r, c]) and math.isfinite(BD[r, c])):
                return NAN_NEW
    l1, l2, _ = eig2(An)
    rho = max(abs(l1), abs(l2))
    if not rho < ms[M_RHO_MAX]:
        ms[M_INFO] = rho
        return UNSTABLE
    if ms[M_COUNT] < ms[M_CAP]:
        return FEW_SAMPLES
    j_new = _prediction_cost(ms, An[0, 0], An[0, 1], An[1, 0], An[1, 1], BD[0, 0], BD[0, 1], BD[1, 0], BD[1, 1])
    c = P_COEF
    j_old = _prediction_cost(ms, s[c], s[c + 1], s[c + 2], s[c + 3], s[c + 4], s[c + 6], s[c + 5], s[c + 7])
    if not j_new <= j_old:
        ms[M_INFO] = j_new
        ms[M_INFO + 1] = j_old
        return COST
    return _design(An, BD, ms, s)


def _prediction_cost(ms, a00, a01, a10, a11, b00, b01, b10, b11):  # pragma: no cover - compiled
    """Mean of the squared scaled one-step prediction errors ``((y+ - A y - B u) / s_y)^2`` of
    ``[i, w]`` over the buffer."""
    n = int(ms[M_CAP])
    s0 = ms[M_INV_SY]
    s1 = ms[M_INV_SY + 1]
    acc = 0.0
    for k in range(n):
        r = M_BUF + 6 * k
        u0, u1, x0, x1 = ms[r], ms[r + 1], ms[r + 2], ms[r + 3]
        e0 = (ms[r + 4] - ((x0 * a00 + x1 * a01) + (u0 * b00 + u1 * b01))) * s0
        e1 = (ms[r + 5] - ((x0 * a10 + x1 * a11) + (u0 * b10 + u1 * b11))) * s1
        acc += e0 * e0 + e1 * e1
    return acc / (2 * n)


def _design(An, BD, ms, s):  # pragma: no cover - compiled
    """The observer's closed-form pole placement (``estimators.observer.design_gains``) on
    ``Ad = An``, ``Dd = BD[:, 1]``; on success the model and gains into ``s``."""
    d0, d1 = BD[0, 1], BD[1, 1]
    if not abs(d1) > 1e-300:
        return DESIGN_NO_FORCE
    c1 = 1.0 / d1  # c = [0, c1]: c^T Dd = 1
    phi1, kappa, p3 = ms[M_PHI1], ms[M_KAPPA], ms[M_P3]
    Pi = np.empty((2, 2))
    Pi[0, 0] = d0 * 0.0
    Pi[0, 1] = d0 * c1
    Pi[1, 0] = d1 * 0.0
    Pi[1, 1] = d1 * c1
    Ae = ms[M_AE : M_AE + 9].reshape((3, 3))
    for r in range(2):
        for k in range(2):
            Ae[r, k] = phi1 * Pi[r, k] + p3 * ((1.0 if r == k else 0.0) - Pi[r, k])
    Ae[0, 2] = d0
    Ae[1, 2] = d1
    Ae[2, 0] = -(kappa * 0.0)
    Ae[2, 1] = -(kappa * c1)
    Ae[2, 2] = 1.0
    if not _schur_stable3(Ae):
        return DESIGN_UNSTABLE
    g = 0.0
    kps = ms[M_KP_SCALE]
    if kps > 0.0:
        W = _dlyap3(Ae, d0, d1)
        g = (c1 * W[1, 2]) / ((c1 * W[1, 1]) * c1)
    kp1 = kps * g * c1
    kp0 = kps * g * 0.0
    c = P_COEF
    for r in range(2):
        for k in range(2):
            s[c + 2 * r + k] = An[r, k]
            s[c + 8 + 2 * r + k] = (An[r, k] - Ae[r, k]) - BD[r, 1] * (kp0 if k == 0 else kp1)
        s[c + 4 + r] = BD[r, 0]
        s[c + 6 + r] = BD[r, 1]
    s[c + 12] = kappa * 0.0
    s[c + 13] = kappa * c1
    s[c + 14] = kp0
    s[c + 15] = kp1
    return ACCEPTED


def _schur_stable3(A):  # pragma: no cover - compiled
    """Whether every eigenvalue of the 3x3 ``A`` lies inside the unit circle (Jury's test on
    its characteristic polynomial ``z^3 + a2 z^2 + a1 z + a0``)."""
    a2 = -(A[0, 0] + A[1, 1] + A[2, 2])
    a1 = (
        A[0, 0] * A[1, 1]
        - A[0, 1] * A[1, 0]
        + A[0, 0] * A[2, 2]
        - A[0, 2] * A[2, 0]
        + A[1, 1] * A[2, 2]
        - A[1, 2] * A[2, 1]
    )
    a0 = -(
        A[0, 0] * (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1])
        - A[0, 1] * (A[1, 0] * A[2, 2] - A[1, 2] * A[2, 0])
        + A[0, 2] * (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0])
    )
    return (
        1.0 + a2 + a1 + a0 > 0.0
        and 1.0 - a2 + a1 - a0 > 0.0
        and abs(a0) < 1.0
        and abs(a0 * a0 - 1.0) > abs(a0 * a2 - a1)
    )


def _dlyap3(Ae, d0, d1):  # pragma: no cover - compiled
    """``W = Ae W Ae^T + z z^T`` with ``z = [d0, d1, 1]``, by Gaussian elimination (partial
    pivoting) of its Kronecker form ``(I - Ae (x) Ae) vec W = vec(z z^T)``; symmetrised."""
    z = np.array([d0, d1, 1.0])
    K = np.empty((9, 10))
    for p in range(3):
        for q in range(3):
            row = 3 * p + q
            for j in range(3):
                for k in range(3):
                    K[row, 3 * j + k] = (1.0 if row == 3 * j + k else 0.0) - Ae[p, j] * Ae[q, k]
            K[row, 9] = z[p] * z[q]
    for col in range(9):
        piv = col
        for r in range(col + 1, 9):
            if abs(K[r, col]) > abs(K[piv, col]):
                piv = r
        if piv != col:
            for k in range(10):
                K[col, k], K[piv, k] = K[piv, k], K[col, k]
        for r in range(col + 1, 9):
            f = K[r, col] / K[col, col]
            for k in range(col, 10):
                K[r, k] -= f * K[col, k]
    x = np.empty(9)
    for r in range(8, -1, -1):
        acc = K[r, 9]
        for k in range(r + 1, 9):
            acc -= K[r, k] * x[k]
        x[r] = acc / K[r, r]
    W = np.empty((3, 3))
    for p in range(3):
        for q in range(3):
            W[p, q] = 0.5 * (x[3 * p + q] + x[3 * q + p])
    return W


# ------------------------------------------------------------------ the electrical adaptation
# State ``es`` of :class:`estimators.electrical_adapt.ElectricalAdaptFxEstimator`: the first
# N_MS values laid out as ``ms`` (only the pole-placement coefficients M_PHI1..M_KP_SCALE and
# the error-system matrix M_AE are used, by :func:`_design`), then the E_* values.
E_PREV = N_MS  # previous sample U, i, w
E_HAS_PREV = N_MS + 3
E_TS = N_MS + 4
E_L = N_MS + 5  # datasheet L [H], Kt [N m/A], J [kg m^2], b [N m s/rad], r [m]
E_KT = N_MS + 6
E_J = N_MS + 7
E_B = N_MS + 8
E_RW = N_MS + 9
E_BETA = N_MS + 10  # forgetting factor
E_ADAPT_KA = N_MS + 11  # Ka adapted with R (1) or kept at the datasheet value (0)
E_LAM0 = N_MS + 12  # prior information of R [A^2] and Ka [(rad/s)^2]
E_TH0 = N_MS + 14  # prior (datasheet) R [Ohm], Ka [V s/rad]
E_S = N_MS + 16  # forgotten data information S00, S01, S11
E_SV = N_MS + 19  # forgotten data moments s0, s1
E_THETA = N_MS + 21  # current estimate R^, Ka^
E_MODEL = N_MS + 23  # R, Ka of the observer's model
E_EVERY = N_MS + 25  # samples between model checks
E_SINCE = N_MS + 26
E_TOL = N_MS + 27  # relative change of R (or Ka) that rebuilds the model
E_CODE = N_MS + 28  # 0: nothing; else the status of a rebuild + 1 (ACCEPTED + 1 = taken)
E_ROWS = N_MS + 29  # regression rows added
N_ES = N_MS + 30

# a rebuild's status besides ACCEPTED, DESIGN_NO_FORCE, DESIGN_UNSTABLE, NAN_NEW
NOT_PHYSICAL = 12  # R^ or Ka^ not finite and > 0: the model is kept


def electrical_sample(U, i, w, es, s):  # pragma: no cover - compiled
    """One sample of the electrically adapted PIO: the observer step on ``s``
    (:func:`estimators._filter_kernels.pio_step`), then the row of the previous sample,
    ``U[t-1] - L (i[t] - i[t-1]) / Ts = R (i[t-1] + i[t]) / 2 + Ka (w[t-1] + w[t]) / 2``, into
    the forgetting least squares with a prior (``estimators.electrical_adapt``), and every
    ``E_EVERY`` rows, when R^ (or Ka^) moved by more than ``E_TOL`` relative, the model rebuilt
    (:func:`_electrical_rebuild`). Returns Fx^ (NaN: the caller decides); ``es[E_CODE]``."""
    fx = pio_step(U, i, w, s)
    es[E_CODE] = 0.0
    if fx != fx:
        es[E_HAS_PREV] = 0.0
        return fx
    if es[E_HAS_PREV] != 0.0:
        pu, pi, pw = es[E_PREV], es[E_PREV + 1], es[E_PREV + 2]
        y = pu - es[E_L] * (i - pi) / es[E_TS]
        p0 = 0.5 * (pi + i)
        p1 = 0.5 * (pw + w)
        beta = es[E_BETA]
        l0 = es[E_LAM0]
        l1 = es[E_LAM0 + 1]
        if es[E_ADAPT_KA] != 0.0:
            s00 = beta * es[E_S] + p0 * p0
            s01 = beta * es[E_S + 1] + p0 * p1
            s11 = beta * es[E_S + 2] + p1 * p1
            v0 = beta * es[E_SV] + p0 * y
            v1 = beta * es[E_SV + 1] + p1 * y
            es[E_S] = s00
            es[E_S + 1] = s01
            es[E_S + 2] = s11
            es[E_SV] = v0
            es[E_SV + 1] = v1
            a00 = l0 + s00
            a11 = l1 + s11
            r0 = l0 * es[E_TH0] + v0
            r1 = l1 * es[E_TH0 + 1] + v1
            det = a00 * a11 - s01 * s01
            es[E_THETA] = (a11 * r0 - s01 * r1) / det
            es[E_THETA + 1] = (a00 * r1 - s01 * r0) / det
        else:
            yk = y - es[E_TH0 + 1] * p1
            s00 = beta * es[E_S] + p0 * p0
            v0 = beta * es[E_SV] + p0 * yk
            es[E_S] = s00
            es[E_SV] = v0
            es[E_THETA] = (l0 * es[E_TH0] + v0) / (l0 + s00)
        es[E_ROWS] += 1.0
        es[E_SINCE] += 1.0
        if es[E_SINCE] >= es[E_EVERY]:
            es[E_SINCE] = 0.0
            tol = es[E_TOL]
            if (
                abs(es[E_THETA] - es[E_MODEL]) > tol * es[E_MODEL]
                or abs(es[E_THETA + 1] - es[E_MODEL + 1]) > tol * es[E_MODEL + 1]
            ):
                es[E_CODE] = _electrical_rebuild(es, s) + 1.0
    es[E_PREV] = U
    es[E_PREV + 1] = i
    es[E_PREV + 2] = w
    es[E_HAS_PREV] = 1.0
    return fx


def _electrical_rebuild(es, s):  # pragma: no cover - compiled
    """The EDWM with ``R^, Ka^`` (``es[E_THETA:]``) in its electrical equation and the datasheet
    mechanical equation, discretised (:func:`zoh2`) and given to the observer with new gains
    (:func:`_design`); the status (ACCEPTED: ``es[E_MODEL:]`` updated)."""
    R = es[E_THETA]
    Ka = es[E_THETA + 1]
    if not (math.isfinite(R) and math.isfinite(Ka) and R > 0.0 and Ka > 0.0):
        return NOT_PHYSICAL
    L = es[E_L]
    J = es[E_J]
    Ac = np.empty((2, 2))
    Ac[0, 0] = -R / L
    Ac[0, 1] = -Ka / L
    Ac[1, 0] = es[E_KT] / J
    Ac[1, 1] = -es[E_B] / J
    Bc = np.zeros((2, 2))
    Bc[0, 0] = 1.0 / L
    Bc[1, 1] = -es[E_RW] / J
    An = np.empty((2, 2))
    BD = np.empty((2, 2))
    zoh2(Ac, Bc, es[E_TS], An, BD)
    for r in range(2):
        for c in range(2):
            if not (math.isfinite(An[r, c]) and math.isfinite(BD[r, c])):
                return NAN_NEW
    status = _design(An, BD, es, s)
    if status == ACCEPTED:
        es[E_MODEL] = R
        es[E_MODEL + 1] = Ka
    return status


KERNELS = (
    "mode3_sample",
    "_extract_and_test",
    "_test_scaled",
    "_pair",
    "physical_states",
    "take_subspace_candidate",
    "take_candidate",
    "_prediction_cost",
    "_design",
    "_schur_stable3",
    "_dlyap3",
    "electrical_sample",
    "_electrical_rebuild",
)


def signatures(nt) -> dict:
    """Signatures of the kernels called from Python (compiled eagerly)."""
    f8, f8c, i8c, f8m = nt.float64, nt.float64[::1], nt.int64[::1], nt.float64[:, :]
    return {
        "mode3_sample": f8(f8, f8, f8, f8c, f8c, f8c, f8c, f8c, i8c),
        "take_candidate": nt.int64(f8m, f8m, f8c, f8c),
        "take_subspace_candidate": nt.int64(f8m, f8m, f8m, f8c, f8c),
        "physical_states": nt.boolean(f8m, f8m, f8c, f8m, f8m),
        "electrical_sample": f8(f8, f8, f8, f8c, f8c),
    }
