"""Calibration: the inversion maths, the verification loop and the validation tables."""
