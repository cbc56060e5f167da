"""The recursive identifier of the discrete EDWM as the identified methods drive it, sample by sample.

:class:`OnlineIdentifier` scales (and optionally prefilters) ``[U, Fx] -> [i, w]`` samples into
one of the recursive identifiers (subspace: :class:`estimators.recursive.RecursiveN4SID`;
regressions: :mod:`estimators.least_squares`) and gives its model back in physical units and
coordinates. :func:`estimators.identification.make_identifier` builds it with a method's defaults.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from . import _online_kernels as OLK
from .errors import ModelExtractionError
from .interface import check_sample
from .least_squares import RecursiveIV, RecursiveLeastSquares
from .prefilter import CommonLowPass
from .recursive import RecursiveN4SID
from .registry import REGRESSION_METHODS, REGRESSION_OPTIONS
from .statespace import StateSpaceModel
from .validation import as_real_scalar, check_sample_time

__all__ = ["OnlineIdentifier"]


class OnlineIdentifier:
    """Recursive identifier of the discrete EDWM from ``[U, Fx]`` -> ``[i, w]`` samples.

    Signals are divided by fixed ``scales = (U [V], Fx [N], i [A], w [rad/s])`` before they enter
    the identifier (better conditioning with noise; the exact noise-free result does not depend
    on them) and the model is converted back. With ``prefilter`` the same low-pass
    (:class:`estimators.prefilter.CommonLowPass`) filters all four signals first: the model is
    unchanged by it, the fit then weighs the band below the cutoff (measurement noise and a
    sensor's few-sample lag above it no longer bias it).

    Parameters
    ----------
    variant : str
        ``"csir"``, ``"cffsir"``, ``"aff"`` (or ``"rn4sid"``, ``"ff"``): the recursive subspace
        identifier (:class:`estimators.recursive.RecursiveN4SID`); ``"rls"``, ``"riv"``: the
        recursive regressions of :mod:`estimators.least_squares`.
    Ts : float
        Sample time [s].
    block_rows, window
        Subspace variants only (defaults 10 and 500 columns; no window for rn4sid and ff).
    beta, update_every
        Forgetting factor and model schedule (all variants).
    scales : sequence of 4 float, optional
        Signal scales; None means 1 (no scaling).
    prefilter : float, optional
        Cutoff [Hz] of the common low-pass; None: no prefilter.
    noise_std : sequence of 4 float, optional
        Subspace variants with ``extraction="structured"`` and rls: standard deviations of white
        measurement noise on ``(U [V], Fx [N], i [A], w [rad/s])`` as the identifier gets them;
        the structured extraction (rls: the model extraction) subtracts their moments
        (bias-compensated least squares, :mod:`estimators.structured`,
        :mod:`estimators.least_squares`). Refused with a prefilter (filtered noise is not
        white). None: plain least squares.
    **options
        Further :class:`RecursiveN4SID` options (``feedthrough`` defaults to False here: the EDWM
        has no direct feedthrough; ``extraction``) or, for rls and riv, ``delta``, ``min_rows``
        and (riv) ``iv_lag``.
    """

    def __init__(
        self,
        variant: str,
        Ts: float,
        *,
        block_rows: int | None = None,
        window: int | None = None,
        beta: float = 1.0,
        update_every: int = 10,
        scales: Sequence[float] | np.ndarray | None = None,
        prefilter: float | None = None,
        noise_std: Sequence[float] | None = None,
        **options: Any,
    ) -> None:
        self.Ts = check_sample_time(Ts)
        self.variant = variant
        sc = np.ones(4) if scales is None else np.asarray(scales, dtype=float).reshape(-1)
        if sc.shape != (4,) or not np.all(np.isfinite(sc)) or np.any(sc <= 0):
            raise ValueError(f"scales must be 4 finite values > 0 (U, Fx, i, w), got {scales!r}")
        if noise_std is not None:
            if variant in REGRESSION_METHODS and variant != "rls":
                raise ValueError(
                    f"noise_std (bias compensation) is an option of the subspace "
                    f"identifiers' structured extraction and of rls, not of {variant!r}"
                )
            if prefilter is not None:
                raise ValueError(
                    "noise_std (bias compensation for white noise) cannot be "
                    "combined with a prefilter (the filtered noise is coloured)"
                )
            ns = np.asarray(noise_std, dtype=float).reshape(-1)
            if ns.shape != (4,) or not np.all(np.isfinite(ns)) or np.any(ns < 0):
                raise ValueError(
                    "noise_std must be 4 finite standard deviations >= 0 "
                    f"(U [V], Fx [N], i [A], w [rad/s]), got {noise_std!r}"
                )
            noise_var = (ns / sc) ** 2  # in the scaled data's units
        if variant in REGRESSION_METHODS:
            if block_rows is not None or window is not None:
                raise ValueError(
                    f"block_rows and window are hyperparameters of the subspace identifiers, not of {variant!r}"
                )
            valid = set(REGRESSION_OPTIONS) - ({"iv_lag"} if variant == "rls" else set())
            bad = sorted(set(options) - valid)
            if bad:
                raise ValueError(
                    f"unknown option(s) {bad} for {variant!r}; valid: "
                    f"{sorted(valid | {'beta', 'update_every', 'prefilter', 'scales'})}"
                )
            cls = RecursiveLeastSquares if variant == "rls" else RecursiveIV
            if noise_std is not None:
                options = {**options, "noise_var": noise_var}
            self.rec: RecursiveLeastSquares | RecursiveIV | RecursiveN4SID = cls(
                2, 2, beta=beta, update_every=update_every, dt=self.Ts, **options
            )
        else:
            opts = {"feedthrough": False, **options}
            if noise_std is not None:
                opts["noise_var"] = noise_var
            if variant in ("rn4sid", "ff"):
                window = None
            elif window is None:
                window = 500
            self.rec = RecursiveN4SID(
                2,
                2,
                2,
                10 if block_rows is None else block_rows,
                variant,
                beta=beta,
                window=window,
                update_every=update_every,
                dt=self.Ts,
                **opts,
            )
        self.scales = sc
        self.prefilter = None if prefilter is None else CommonLowPass(prefilter, self.Ts, 4)
        # the kernel's state (estimators._online_kernels): inverse scales, prefilter flags,
        # scratch; the prefilter's own state array (a placeholder without prefilter)
        self._os = np.zeros(OLK.N_OS)
        self._os[OLK.O_INV_SU : OLK.O_INV_SU + 2] = 1.0 / sc[:2]
        self._os[OLK.O_INV_SY : OLK.O_INV_SY + 2] = 1.0 / sc[2:]
        self._os[OLK.O_FILTER] = self.prefilter is not None
        self._lp = self.prefilter._st if self.prefilter is not None else np.zeros(1)
        self._regression = variant in REGRESSION_METHODS
        # structured extraction and the regressions identify in physical coordinates (C = I)
        self._states_measured = variant in REGRESSION_METHODS or (
            getattr(self.rec, "extraction", "subspace") == "structured"
        )
        self._phys: StateSpaceModel | None = None
        self._eig: np.ndarray | None = None

    def update(self, U: float, Fx: float, i: float, w: float) -> bool:
        """Feed one sample; returns True when a new model was extracted."""
        if not (isinstance(U, float) and isinstance(Fx, float) and isinstance(i, float) and isinstance(w, float)):
            U, i, w = check_sample(U, i, w)
            Fx = as_real_scalar(Fx, "Fx", " [N]")
        rec, os = self.rec, self._os
        kern = rec._kernels()
        if isinstance(rec, RecursiveN4SID):
            code = kern.subspace_sample(U, Fx, i, w, os, self._lp, rec._fa, rec._ia)
        else:
            code = kern.regression_sample(U, Fx, i, w, os, self._lp, rec._ra, rec._ri)
        return self._after_sample(code)

    def _after_sample(self, code: int) -> bool:
        """The identifier's part of a kernel code (NaN policy, extraction, (re)start); True
        when a new model was extracted."""
        if code <= 1 and code >= 0:  # filling, added / no row, row: nothing to do (most samples)
            return False
        # the sample (read by the messages of the NaN policy only: code < 0)
        os = self._os
        new = self.rec._after_step(code, os[OLK.O_U : OLK.O_U + 2], os[OLK.O_Y : OLK.O_Y + 2])
        if new:
            self._phys = None
            self._eig = None
        return new

    @property
    def _prefilter_from_next(self) -> bool:
        """The prefilter's next sample sets its steady state (data that start in operation)."""
        return bool(self._os[OLK.O_FROM_NEXT])

    def _last_input(self) -> np.ndarray:
        """``[u, y]`` of the last sample as the identifier got it (filtered, scaled)."""
        return self._os[OLK.O_U : OLK.O_Y + 2].copy()

    def break_sequence(self, at_rest: bool = True) -> None:
        """A break in the data: no Hankel column or regression row spans it; the model is kept.

        The prefilter restarts from rest (``at_rest``: a new run from standstill, all signals
        zero before it) or, with ``at_rest=False`` (data that start in operation, e.g. an online
        estimator's first sample at speed), from the next sample as a steady state.
        """
        if self.prefilter is not None:
            self.prefilter.reset()
            self._os[OLK.O_FROM_NEXT] = not at_rest
        self.rec.break_sequence()

    def has_model(self) -> bool:
        """Whether a model has been identified."""
        return self.rec.has_model()

    def model_physical(self) -> StateSpaceModel:
        """Current model in physical units and coordinates: ``x = [i, w]``, ``C = I``,
        ``B = [B_U, B_Fx]`` (2, 2), ``D = 0``.

        Raises
        ------
        NotReadyError
            No model yet.
        ModelExtractionError
            The identified ``C`` cannot be inverted.
        """
        if self._phys is None:
            model = self.rec.model()
            su, sy = self.scales[:2], self.scales[2:]
            if self._states_measured:
                # C = I in scaled coordinates: x_phys = diag(sy) x, elementwise
                A, B = np.empty((2, 2)), np.empty((2, 2))
                if not self.rec._kernels().physical_states(model.A, model.B, self.scales, A, B):
                    raise ModelExtractionError("the identified model contains NaN/Inf")
                self._phys = StateSpaceModel._trusted(A, B, np.eye(2), np.zeros((2, 2)), self.Ts)
            else:
                unscaled = StateSpaceModel(
                    model.A,
                    model.B / su[None, :],
                    model.C * sy[:, None],
                    model.D * sy[:, None] / su[None, :],
                    self.Ts,
                    model.singular_values,
                )
                self._phys = unscaled.to_physical()
        return self._phys

    def eigenvalues(self) -> np.ndarray | None:
        """Discrete eigenvalues of the current model, or None before the first model."""
        if not self.rec.has_model():
            return None
        if self._eig is None:
            self._eig = self.rec.eigenvalues()
        return self._eig.copy()
