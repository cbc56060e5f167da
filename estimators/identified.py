"""The identified Fx estimator: identified EDWM + improved PIO, optionally adapting online.

:class:`IdentifiedFxEstimator` is what the identified methods (``csir``, ``cffsir``, ``aff``,
``rls``, ``riv``) run per wheel: mode 2 keeps the offline model of
:func:`estimators.identification.identify`, mode 3 keeps identifying on ``[U, Fx^]`` and gives
the observer every new model that passes the acceptance test (kernels:
:mod:`estimators._adapt_kernels`).
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any

import numpy as np

from . import _adapt_kernels as AK
from .edwm import EDWMParams, continuous_matrices
from .errors import ModelExtractionError, NotReadyError
from .identification import IdentificationResult, physical_edwm
from .interface import check_sample
from .least_squares import RecursiveLeastSquares
from .observer import DEFAULT_POLES, PIObserver, pole_coefficients
from .online_identifier import OnlineIdentifier
from .recursive import RecursiveN4SID
from .validation import check_memory, check_positive_int, check_real
from .zoh import continuous_equivalent, no_log_message, zoh_integral

__all__ = ["IdentifiedFxEstimator"]


class IdentifiedFxEstimator:
    """Identified EDWM + improved PIO, optionally adapting online (modes 2 and 3).

    Parameters
    ----------
    identification : IdentificationResult
        The offline identification (its identifier is copied, not shared).
    Ts : float
        Sample time [s].
    online : bool
        Mode 3 (True): feed ``[U, Fx^] -> [i, w]`` to the identifier and take new models.
        Mode 2 (False): keep the offline model.
    poles, kp_scale
        Observer design (see :mod:`estimators.observer`).
    max_spectral_radius : float
        Online models with an eigenvalue of modulus >= this are rejected (the EDWM is stable).
    accept_samples : int
        Recent samples of the one-step prediction test a new online model must pass.
    force_column : {"identified", "nominal"}
        Force input column of the observer's model: the identified one (the paper), or
        ``Gamma(Ad) [0, -r/J]^T`` from the identified ``Ad`` and the nominal ``r, J`` of
        ``params`` (a hybrid for data whose force is too smooth to identify its column:
        the wheel radius and inertia are well known, the resistance is what drifts).
    params : EDWMParams, optional
        Needed by ``force_column="nominal"``.
    nonfinite : {"raise", "skip"}
        Policy of the observer for NaN/Inf samples (see :class:`estimators.observer.PIObserver`);
        non-finite samples are never fed to the online identifier.

    Attributes
    ----------
    models_accepted_, models_rejected_ : int
        Online model updates taken / refused (a refused model leaves the observer unchanged).
    last_rejection_ : str or None
        Why the last online model was refused.
    """

    #: why the last online model was refused: a message, or the kernel's status with the values
    #: the message is formed from when it is read (:attr:`last_rejection_`); None: none was
    _rejection: str | tuple[Any, ...] | None

    def __init__(
        self,
        identification: IdentificationResult,
        Ts: float,
        *,
        online: bool = True,
        poles: Sequence[complex] = DEFAULT_POLES,
        kp_scale: float = 1.0,
        max_spectral_radius: float = 1.0,
        accept_samples: int = 200,
        force_column: str = "identified",
        params: EDWMParams | None = None,
        nonfinite: str = "raise",
    ) -> None:
        self.method = identification.method
        self.Ts = float(Ts)
        if identification.identifier.Ts != self.Ts:
            raise ValueError(f"Ts={Ts} differs from the identification sample time {identification.identifier.Ts}")
        self.online = bool(online)
        if self.online and identification.electrical_identifier is not None:
            raise ValueError(
                "online=True (mode 3) is not available for a model identified with "
                "electrical_row='compensated' (two identifiers on differently filtered data); use online=False"
            )
        if self.online and isinstance(getattr(identification.identifier, "rec", None), RecursiveLeastSquares):
            if identification.identifier.rec.noise_var is not None:
                raise ValueError(
                    "online=True (mode 3) is not available for rls with noise_std (its bias compensation is "
                    "applied at the offline model extraction, not in the online kernels); use online=False"
                )
        self.identifier: OnlineIdentifier | None = copy.deepcopy(identification.identifier) if online else None
        if self.identifier is not None:
            # the data estimated on are a new record, which may start in operation (at speed)
            self.identifier.break_sequence(at_rest=False)
        Ad, Bu, Dd = physical_edwm(identification.model)
        if force_column not in ("identified", "nominal"):
            raise ValueError(f"force_column must be 'identified' or 'nominal', got {force_column!r}")
        if force_column == "nominal" and not isinstance(params, EDWMParams):
            raise ValueError("force_column='nominal' needs params=EDWMParams(...) (r, J)")
        try:
            gamma = zoh_integral(Ad, self.Ts)
        except ValueError as exc:
            raise ModelExtractionError(
                f"{self.method}: the identified model is rejected: it is not the zero-order-hold "
                f"discretisation of a continuous-time EDWM ({exc}); the force column cannot be "
                "anchored in continuous time. Typical cause: data that do not determine the model "
                "(noise, an input collinear with the states); see docs/method.md, identification"
            ) from exc
        if force_column == "identified":
            # Fx column anchor (mode 3): continuous Fx input vector of the offline model
            self._Dc = np.linalg.solve(gamma, Dd)
        else:
            assert isinstance(params, EDWMParams)  # refused above otherwise
            self._Dc = continuous_matrices(params).D[:, 0]
            Dd = gamma @ self._Dc
        # mode 3 anchor: the offline model's continuous mechanical equation (row w of A_c and
        # the voltage's entry there), which online data with Fx^ as the force cannot determine
        Ac_off, Bc_off = continuous_equivalent(Ad, Bu.reshape(2, 1), self.Ts)
        self._mech_row = Ac_off[1].copy()
        self._mech_bu = float(Bc_off[1, 0])
        self.force_column = force_column
        self.observer = PIObserver(Ad, Bu, Dd, Ts, improved=True, poles=poles, kp_scale=kp_scale, nonfinite=nonfinite)
        self.max_spectral_radius = check_real(max_spectral_radius, "max_spectral_radius")
        self.nonfinite = nonfinite
        self.models_accepted_ = 0
        self.models_rejected_ = 0
        self.last_rejection_ = None
        self.accept_samples = check_positive_int(accept_samples, "accept_samples")
        check_memory(
            48 * self.accept_samples,
            f"accept_samples={accept_samples}",
            "the online acceptance test's sample buffer (6 float64 per sample)",
        )
        self._ms = self._online_state(identification.identifier.scales, poles)
        # the per-sample kernel and its arguments, looked up on first use
        self._kstep: tuple[Any, tuple[np.ndarray, ...]] | None = None

    def _online_state(self, scales: np.ndarray, poles: Sequence[complex]) -> np.ndarray:
        """The mode-3 kernels' state (:mod:`estimators._adapt_kernels`): the fixed parts of the
        model update, then the buffer of recent aligned samples ``[U, Fx^, i, w, i+, w+]``."""
        ms = np.zeros(AK.N_MS + 6 * self.accept_samples)
        ms[AK.M_CAP] = self.accept_samples
        ms[AK.M_INV_SY : AK.M_INV_SY + 2] = 1.0 / scales[2:]
        ms[AK.M_RHO_MAX] = self.max_spectral_radius
        ms[AK.M_TS] = self.Ts
        ms[AK.M_MECH : AK.M_MECH + 2] = self._mech_row
        ms[AK.M_MECH_BU] = self._mech_bu
        ms[AK.M_DC : AK.M_DC + 2] = self._Dc
        obs = self.observer
        ms[AK.M_PHI1], ms[AK.M_KAPPA], ms[AK.M_P3] = pole_coefficients(poles, self.Ts)
        ms[AK.M_KP_SCALE] = obs.kp_scale if obs.improved else 0.0
        ms[AK.M_SCALES : AK.M_SCALES + 4] = scales
        return ms

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_kstep"] = None  # the kernels are per process
        return state

    def update(self, U: float, i: float, w: float) -> float:
        """One sample: ``U`` [V], ``i`` [A], ``w`` [rad/s] -> Fx^ [N] (errors as
        :meth:`ModelBasedEstimator.update`).

        Mode 3: one kernel call (:mod:`estimators._adapt_kernels`) runs the observer and feeds
        ``Fx^[t]``, computed from ``y[t]`` (which depends on Fx up to ``t-1``: the force that
        acted over the previous sample), with ``U[t-1], y[t-1]`` to the identifier and the
        acceptance buffer; a new identified model is then tested (:meth:`_take_model`).
        """
        if not (isinstance(U, float) and isinstance(i, float) and isinstance(w, float)):
            U, i, w = check_sample(U, i, w)
        if self.identifier is None:
            return self.observer._update2(U, i, w)
        step = self._kstep
        if step is None:
            step = self._bind_kernel()
        fx = step[0](U, i, w, *step[1])
        if fx != fx:  # a NaN/Inf sample or a diverging observer: no sample for the identifier
            self._ms[AK.M_HAS_PREV] = 0.0
            return self.observer._after_nan(U, i, w)
        code = self._ms[AK.M_CODE]
        if code == 0.0 or code == 1.0:  # nothing for the identifier's caller (most samples)
            return fx
        if code == AK.TAKEN:  # a model formed and tested in the kernel
            self._taken()
        elif code == AK.NOT_EXTRACTED:  # (the structured extraction of a subspace identifier)
            ms, rec = self._ms, self.identifier.rec
            assert isinstance(rec, RecursiveN4SID)
            rec._structured_outcome(int(ms[AK.M_EXTRACT]), None, None, float(ms[AK.M_EXINFO]))
        elif self.identifier._after_sample(int(code)):
            self._take_model()
        return fx

    def _taken(self) -> None:
        """The Python part of a model the kernel formed and tested: the identifier's model
        (built when asked for), then the outcome of the test."""
        ident = self._online()
        ident.rec._kernel_model(self._ms, AK.M_MODEL)
        ident._phys = None
        ident._eig = None
        self._outcome(int(self._ms[AK.M_CAND]), None)

    def _online(self) -> OnlineIdentifier:
        """The online identifier (mode 3: the callers of this run only with one)."""
        ident = self.identifier
        if ident is None:
            raise RuntimeError(f"{self.method}: mode 2 (online=False) has no online identifier")
        return ident

    def _bind_kernel(self) -> tuple[Any, tuple[np.ndarray, ...]]:
        """The per-sample kernel of this identifier and its state arrays."""
        ident = self._online()
        rec = ident.rec
        ids = (rec._fa, rec._ia) if isinstance(rec, RecursiveN4SID) else (rec._ra, rec._ri)
        self._ms[AK.M_REGRESSION] = ident._regression
        step = (rec._kernels().mode3_sample, (self._ms, self.observer._s, ident._os, ident._lp) + ids)
        self._kstep = step
        return step

    def _take_model(self) -> None:
        """Test the identifier's new model and give it to the observer when it passes.

        Online the force input is the observer's own estimate: the force column and the
        mechanical equation it enters are not identifiable from these data (B_Fx k with Fx^/k
        fits as well, and any error of Fx^ is absorbed by the w equation). The new model
        contributes its continuous electrical equation (the one a drifting winding resistance
        changes); the mechanical equation and the continuous Fx input vector stay those of the
        offline identification (measured Fx), and the whole is discretised again (ZOH). It is
        taken when it is finite and stable and its one-step prediction cost on the recent
        samples is not above the current model's (:func:`estimators._adapt_kernels.take_candidate`).
        """
        ident, ms = self._online(), self._ms
        kern = ident.rec._kernels()
        try:
            if ident._states_measured:
                model = ident.model_physical()
                status = kern.take_candidate(model.A, model.B, ms, self.observer._s)
            else:  # physical coordinates in the kernel (model_physical's transformation)
                model = ident.rec.model()
                status = kern.take_subspace_candidate(model.A, model.B, model.C, ms, self.observer._s)
        except (ModelExtractionError, NotReadyError, np.linalg.LinAlgError) as exc:
            self._reject(str(exc))
            return
        self._outcome(status, model.A)

    def _outcome(self, status: int, A: np.ndarray | None) -> None:
        """Count the candidate model ``A`` (physical coordinates; None: the scaled one of the
        kernel) taken or refused (the message formed when it is read)."""
        ms = self._ms
        if status == AK.ACCEPTED:
            self.observer._adopt_coefficients(ms[AK.M_AE : AK.M_AE + 9].reshape(3, 3).copy())
            self.models_accepted_ += 1
            return
        self.models_rejected_ += 1
        # the message is formed when it is read (most candidates are refused by their cost)
        if status in (AK.COST, AK.UNSTABLE, AK.C_SINGULAR):
            self._rejection = (status, float(ms[AK.M_INFO]), float(ms[AK.M_INFO + 1]))
        elif status == AK.DESIGN_UNSTABLE:
            self._rejection = (status, ms[AK.M_AE : AK.M_AE + 9].reshape(3, 3).copy())
        else:  # eigenvalues for the message: the scaled model's are the physical model's
            A = ms[AK.M_MODEL : AK.M_MODEL + 4].reshape(2, 2) if A is None else A
            self._rejection = (status, A.copy())

    @property
    def last_rejection_(self) -> str | None:
        """Why the last online model was refused (None: none was)."""
        why = self._rejection
        if why is None or isinstance(why, str):
            return why
        status, arg = why[0], why[1]
        if status == AK.COST:
            return f"one-step prediction cost {arg:.6g} not below the current model's {why[2]:.6g}"
        if status == AK.UNSTABLE:
            return f"unstable model (spectral radius {arg:.6g})"
        if status == AK.C_SINGULAR:
            return (
                f"C is singular or ill-conditioned (cond={arg:.3g} > "
                f"{AK.C_COND_LIMIT:.3g}); cannot convert to physical coordinates"
            )
        if status == AK.DESIGN_UNSTABLE:
            rho = float(np.max(np.abs(np.linalg.eigvals(arg))))
            return f"error dynamics not stable: spectral radius {rho:.6g} >= 1"
        return _rejection_message(status, arg)

    @last_rejection_.setter
    def last_rejection_(self, why: str | None) -> None:
        self._rejection = why

    def _reject(self, why: str) -> None:
        self.models_rejected_ += 1
        self.last_rejection_ = why

    def eigenvalues(self) -> np.ndarray:
        """Discrete eigenvalues of the model the observer uses now."""
        return self.observer.eigenvalues()


def _rejection_message(status: int, A: np.ndarray) -> str:
    """Why :meth:`IdentifiedFxEstimator._take_model` refused the model ``A`` (physical
    coordinates) with the kernel's status (:mod:`estimators._adapt_kernels`)."""
    if status == AK.NAN_IDENTIFIED:
        return "the identified model contains NaN/Inf"
    if status in (AK.NAN_MODEL, AK.NAN_NEW):
        return "model contains NaN/Inf"
    if status == AK.NO_LOG:
        lam = np.linalg.eigvals(A).astype(complex)
        bad = (np.abs(lam.imag) <= 1e-12 * np.abs(lam)) & (lam.real <= 0)
        return f"no continuous-time equivalent of the model ({no_log_message(lam[bad])})"
    if status == AK.DEFECTIVE:
        return "no continuous-time equivalent of the model (Ad is (nearly) defective)"
    if status == AK.FEW_SAMPLES:
        return "not enough recent samples for the acceptance test"
    return "Dd has no wheel-speed component: Fx does not act on w and is unobservable"
