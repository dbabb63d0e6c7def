"""Verification: alignment, filtering, differentiation, metrics, kinetics, reports."""
