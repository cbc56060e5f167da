"""Fx estimators for electric drive wheels: EDWM physics, PI observers, Kalman baseline,
batch and recursive subspace identification (N4SID, RN4SID, C-SIR, CFF-SIR, adaptive).

Pure numerics: no file I/O, no dependency on fmpy or on :mod:`testbench`.
"""
