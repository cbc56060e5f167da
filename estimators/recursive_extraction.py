"""Model extraction of :class:`estimators.recursive.RecursiveN4SID` from its compressed data:
the Python side of the extraction kernels (:mod:`estimators._rec_extract`,
:mod:`estimators._structured_kernels`) and the full-``eigh`` extraction they fall back to.

:class:`ModelExtraction` is the identifier's base below the recursion: it reads the state the
recursion keeps (the swept matrix ``S`` and, for the structured extraction, the moments ``M``)
and sets the current model, ``subspace_iterations_``, ``extraction_failures_`` and
``last_error_``.
"""

from __future__ import annotations

import numpy as np

from . import _jit
from . import _rec_state as layout
from .errors import ModelExtractionError
from .recursive_options import RecursiveConfig
from .statespace import LazyModel, StateSpaceModel
from .subspace_core import extract_model

__all__ = ["ModelExtraction"]


class ModelExtraction(RecursiveConfig, _jit.KernelUser):
    """Model extraction from the state of a recursive subspace identifier (its base class)."""

    #: the current model (built on first access when a kernel extracted it)
    _model = LazyModel()

    #: subspace iterations of the warm-started extraction before falling back to the full eigh
    SUBSPACE_MAXITER = 12
    #: convergence: Ritz residual norms <= this times the gap theta_n - theta_(n+1)
    SUBSPACE_TOL = 1e-12

    # the identifier's state the extraction reads and writes (set by RecursiveN4SID)
    _fa: np.ndarray
    _ia: np.ndarray
    _ist: np.ndarray
    _S: np.ndarray
    _Q: np.ndarray
    extraction_failures_: int
    last_error_: str | None
    subspace_iterations_: int

    def _lose_excitation(self, why: str) -> None:
        """Stop the recursion: the data no longer excite the system (the identifier's)."""
        raise NotImplementedError

    def _extract(self) -> bool:
        """A new model by the configured extraction; True when one was taken."""
        self._ist[layout.I_SINCE_EXTRACT] = 0
        if self.extraction == "structured":
            return self._extract_structured()
        return self._extract_subspace()

    def _extract_structured(self) -> bool:
        """Structured extraction (known ``C = I``) from the moments ``M``
        (:func:`estimators._structured_kernels.extract_structured`)."""
        status, A, B, info = self._kernels().extract_structured(self._fa, self._ia)
        return self._structured_outcome(status, A, B, info)

    def _structured_outcome(self, status: int, A: np.ndarray | None, B: np.ndarray | None, info: float) -> bool:
        """The Python part of :func:`estimators._structured_kernels.extract_structured`'s outcome."""
        self.subspace_iterations_ = 0
        if status == layout.COND_FAIL:
            self._lose_excitation(f"cond(U U^T) bound {info:.3g}")
            return False
        if status != layout.OK:
            self.extraction_failures_ += 1
            limit = (
                ""
                if self.info_cond_max is None
                else (f", above info_cond_max = {self.info_cond_max:.3g}: the last model is kept")
            )
            self.last_error_ = (
                "structured extraction: the normal equations of x+ = A x + B u are singular "
                f"(condition {info:.3g} of the scaled [x; u] moments{limit}): the data do not "
                "determine the model (too little or collinear excitation)"
            )
            return False
        l = self.l  # noqa: E741
        self._model = StateSpaceModel._trusted(A, B, np.eye(l), np.zeros((l, self.m)), self.dt)
        return True

    def _kernel_model(self, src: np.ndarray, off: int) -> None:
        """A structured model a kernel extracted (and left at ``src[off:]``: A, then B)."""
        self.subspace_iterations_ = 0
        LazyModel.pending(self, src, off, self.l, self.m, self.dt)

    def _extract_subspace(self) -> bool:
        """Subspace extraction by the warm-started kernel; the full ``eigh`` decides the first
        model after a (re)start and the hard cases."""
        status, A, B, C, D, sv, info, iters = self._kernels().extract(
            self._fa, self._ia, self.SUBSPACE_TOL, self.SUBSPACE_MAXITER
        )
        if status == layout.OK:
            self.subspace_iterations_ = iters
            self._model = StateSpaceModel._trusted(A, B, C, D, self.dt, sv)
            return True
        if status == layout.COND_FAIL:
            self._lose_excitation(f"cond(U U^T) bound {info:.3g}")
            return False
        return self._extract_full()

    def _extract_full(self) -> bool:
        """Subspace extraction with the full ``eigh`` of ``Xi`` (it also gives the next warm
        start: the ``n + 1`` leading eigenvectors)."""
        self.subspace_iterations_ = -1
        mi = self.mi
        S = self._S
        try:
            model, Sn, Sp = extract_model(
                S[mi:, mi:],
                S[mi:, :mi],
                self.n,
                self.m,
                self.l,
                self.block_rows,
                row_beta=self.row_beta,
                feedthrough=self.feedthrough,
                dt=self.dt,
            )
        except (ModelExtractionError, np.linalg.LinAlgError) as exc:
            self.extraction_failures_ += 1
            self.last_error_ = str(exc)
            return False
        self._model = model
        k = self._Q.shape[1]
        self._Q[:, : self.n] = Sn
        if k > self.n:
            self._Q[:, self.n] = Sp[:, -1]
        self._ist[layout.I_HAS_Q] = 1
        return True
