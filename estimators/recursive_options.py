"""Configuration of :class:`estimators.recursive.RecursiveN4SID`: the variants, the options
with their defaults, and the checks of every hyperparameter (a clear ``ValueError`` naming the
argument for anything out of range).

:class:`RecursiveConfig` holds the checked values as attributes (``n``, ``m``, ``l``,
``block_rows``, ``variant``, ``beta``, ``window``, ``update_every``, ``mi = m i``,
``li = l i``, and one per option: ``feedthrough``, ``row_weighting``, ``row_beta``,
``refresh_every``, ``check_every``, ``rcond_tol``, ``downdate_tol``, ``min_columns``,
``nonfinite``, ``dt``, ``extraction``, ``noise_var``, ``info_cond_max``; for ``"aff"`` also
``beta_min``, ``aff_threshold``, ``aff_tau_fast``, ``aff_tau_slow``); the identifier is one.
The options themselves are documented on :class:`estimators.recursive.RecursiveN4SID`.
"""

from __future__ import annotations

import numpy as np

from .subspace_core import RCOND_TOL
from .validation import (
    check_beta,
    check_nonfinite_policy,
    check_orders,
    check_positive_int,
    check_real,
    check_sample_time,
)

__all__ = ["RecursiveConfig", "VARIANTS", "EXTRACTIONS", "WINDOWED", "OPTION_DEFAULTS", "AFF_OPTIONS"]

VARIANTS = ("rn4sid", "ff", "csir", "cffsir", "aff")
#: model extractions from the compressed data: the subspace one (SVD of Xi, any n, m, l) and
#: the structured one (known C = I, least squares from the moments, estimators.structured)
EXTRACTIONS = ("subspace", "structured")
WINDOWED = ("csir", "cffsir", "aff")

OPTION_DEFAULTS = {
    "feedthrough": True,
    "row_weighting": None,  # None: True for cffsir/aff, False otherwise
    "refresh_every": 2000,
    "check_every": None,  # None: block_rows
    "rcond_tol": RCOND_TOL,
    "downdate_tol": 1e-9,
    "min_columns": None,  # None: m*block_rows + n
    "nonfinite": "raise",
    "dt": None,
    "extraction": "subspace",  # or "structured" (known C = I: n == l, no feedthrough)
    # structured extraction: white measurement-noise variances (m inputs, then l outputs, in
    # the data's units squared) whose moments are subtracted (bias compensation); None: none
    "noise_var": None,
    # structured extraction, excitation-aware updating: no new model (the last one kept) while
    # the condition number of the Jacobi-scaled normal matrix exceeds this; None: 1 / rcond_tol
    "info_cond_max": None,
    # adaptive forgetting ("aff")
    "beta_min": None,  # None: max(0.5, 1 - 10 (1 - beta)), and <= beta
    "aff_threshold": 10.0,
    "aff_tau_fast": None,  # None: block_rows [columns]
    "aff_tau_slow": None,  # None: 4 * window [columns]
}

#: the options only the adaptive forgetting reads
AFF_OPTIONS = ("beta_min", "aff_threshold", "aff_tau_fast", "aff_tau_slow")


class RecursiveConfig:
    """The checked hyperparameters of a recursive subspace identifier (the arguments of
    :class:`estimators.recursive.RecursiveN4SID`, documented there)."""

    def __init__(
        self,
        n: int,
        m: int,
        l: int,  # noqa: E741
        block_rows: int,
        variant: str,
        beta: float = 1.0,
        window: int | None = None,
        update_every: int = 1,
        **options: object,
    ) -> None:
        unknown = sorted(set(options) - set(OPTION_DEFAULTS))
        if unknown:
            raise ValueError(
                f"unknown option(s) {unknown} for RecursiveN4SID; valid options: {sorted(OPTION_DEFAULTS)}"
            )
        opts = {**OPTION_DEFAULTS, **options}
        if variant not in VARIANTS:
            raise ValueError(f"variant must be one of {list(VARIANTS)}, got {variant!r}")
        self.n = check_positive_int(n, "n")
        self.m = check_positive_int(m, "m")
        self.l = check_positive_int(l, "l")
        check_orders(self.n, block_rows, self.l)
        self.block_rows = i = int(block_rows)
        self.variant = variant
        self.beta = check_beta(beta)
        if variant in ("rn4sid", "csir") and self.beta != 1.0:
            raise ValueError(
                f"beta must be 1 for variant {variant!r} (no forgetting), got {beta!r}; use "
                "'ff' or 'cffsir' for forgetting"
            )
        self.mi = self.m * i
        self.li = self.l * i
        self.window = self._checked_window(window)
        self.update_every = check_positive_int(update_every, "update_every")
        self._set_options(opts)
        if variant == "aff":
            self._set_aff_options(opts)
        else:
            for key in AFF_OPTIONS:
                if key in options:
                    raise ValueError(f"option {key!r} is only used by variant 'aff'")
        self._configured()

    def _configured(self) -> None:
        """Called last by the constructor, every hyperparameter checked: where a subclass sets up
        its state (:class:`estimators.recursive.RecursiveN4SID`), so that it keeps this
        signature without repeating it; nothing here."""

    def _checked_window(self, window: object) -> int | None:
        """The window [columns] of a windowed variant (required there, refused otherwise)."""
        need = self.mi + self.n
        if self.variant not in WINDOWED:
            if window is not None:
                raise ValueError(f"window is only used by variants {list(WINDOWED)}, not {self.variant!r}")
            return None
        if window is None:
            raise ValueError(f"window is required for variant {self.variant!r}")
        window = check_positive_int(window, "window")
        if window < need:
            raise ValueError(
                f"window={window} is too small for block_rows={self.block_rows}: need at least "
                f"m*block_rows + n = {need} columns (so that U U^T is invertible and Xi has "
                "rank n); several times that is advisable with noise"
            )
        return window

    def _set_options(self, opts: dict) -> None:
        """The options every variant has (``**options`` of the constructor)."""
        i, window, need = self.block_rows, self.window, self.mi + self.n
        self.feedthrough = bool(opts["feedthrough"])
        rw = opts["row_weighting"]
        if rw is not None and not isinstance(rw, (bool, np.bool_)):
            raise ValueError(f"row_weighting must be True, False or None (the variant's default), got {rw!r}")
        self.row_weighting = (self.variant in ("cffsir", "aff")) if rw is None else bool(rw)
        self.row_beta = self.beta if (self.row_weighting and self.beta != 1.0) else None
        self.refresh_every = check_positive_int(opts["refresh_every"], "refresh_every")
        ce = opts["check_every"]
        self.check_every = i if ce is None else check_positive_int(ce, "check_every")
        self.rcond_tol = check_real(opts["rcond_tol"], "rcond_tol")
        self.downdate_tol = check_real(opts["downdate_tol"], "downdate_tol")
        mc = opts["min_columns"]
        self.min_columns = need if mc is None else check_positive_int(mc, "min_columns")
        if self.min_columns < need:
            raise ValueError(f"min_columns must be >= m*block_rows + n = {need}, got {mc!r}")
        if window is not None and self.min_columns > window:
            raise ValueError(f"min_columns={self.min_columns} exceeds window={window}")
        self.nonfinite = check_nonfinite_policy(opts["nonfinite"])
        self.dt = None if opts["dt"] is None else check_sample_time(opts["dt"], "dt")
        self.extraction = opts["extraction"]
        if self.extraction not in EXTRACTIONS:
            raise ValueError(f"extraction must be one of {list(EXTRACTIONS)}, got {self.extraction!r}")
        if self.extraction == "structured" and (self.n != self.l or self.feedthrough):
            raise ValueError(
                "extraction='structured' identifies x+ = A x + B u with the states measured "
                f"(y = x: n == l, feedthrough=False); got n={self.n}, l={self.l}, "
                f"feedthrough={self.feedthrough}"
            )
        nv = opts["noise_var"]
        self.noise_var = None
        if nv is not None:
            if self.extraction != "structured":
                raise ValueError("noise_var (bias compensation) needs extraction='structured'")
            arr = np.asarray(nv, dtype=float).reshape(-1)
            if arr.shape != (self.m + self.l,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
                raise ValueError(
                    f"noise_var must be {self.m + self.l} finite variances >= 0 (m = {self.m} "
                    f"inputs, then l = {self.l} outputs), got {nv!r}"
                )
            self.noise_var = arr
        icm = opts["info_cond_max"]
        self.info_cond_max = None
        if icm is not None:
            if self.extraction != "structured":
                raise ValueError("info_cond_max (excitation-aware updating) needs extraction='structured'")
            icm = check_real(icm, "info_cond_max")
            if not icm > 1.0:
                raise ValueError(f"info_cond_max must be > 1 (a condition number), got {icm!r}")
            self.info_cond_max = icm

    def _set_aff_options(self, opts: dict) -> None:
        """The adaptive forgetting's options (variant ``"aff"``)."""
        bmin = opts["beta_min"]
        if bmin is None:
            bmin = min(self.beta, max(0.5, 1.0 - 10.0 * (1.0 - self.beta)))
        self.beta_min = check_beta(bmin, "beta_min")
        if self.beta_min > self.beta:
            raise ValueError(f"beta_min={self.beta_min} must not exceed beta={self.beta} (the upper bound)")
        kappa = check_real(opts["aff_threshold"], "aff_threshold")
        if not kappa > 1.0:
            raise ValueError(f"aff_threshold must be > 1, got {opts['aff_threshold']!r}")
        self.aff_threshold = kappa
        tf = opts["aff_tau_fast"]
        ts = opts["aff_tau_slow"]
        self.aff_tau_fast = float(self.block_rows) if tf is None else check_real(tf, "aff_tau_fast")
        window = self.window
        assert window is not None  # "aff" is a windowed variant: _checked_window required one
        self.aff_tau_slow = float(4 * window) if ts is None else check_real(ts, "aff_tau_slow")
        if not (self.aff_tau_fast >= 1.0 and self.aff_tau_slow >= 1.0):
            raise ValueError("aff_tau_fast and aff_tau_slow must be >= 1 [columns]")
