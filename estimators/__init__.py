"""Fx estimators for electric drive wheels: EDWM physics, PI observers, Kalman baseline,
batch and recursive subspace identification (N4SID, RN4SID, C-SIR, CFF-SIR, adaptive).

Pure numerics: no file I/O, no dependency on fmpy or on :mod:`testbench`.

Modules: :mod:`~estimators.edwm` (model, ZOH, eigenvalues), :mod:`~estimators.subspace`
(``n4sid``, ``RecursiveN4SID``), :mod:`~estimators.recursive`, :mod:`~estimators.subspace_core`,
:mod:`~estimators.statespace`, :mod:`~estimators.observer` (classic PI and improved PIO),
:mod:`~estimators.kalman`, :mod:`~estimators.pipeline` (what the testbench runs),
:mod:`~estimators.registry` (the method ids, labels and kinds),
:mod:`~estimators.errors`. Equations as implemented: ``docs/method.md``.
"""
