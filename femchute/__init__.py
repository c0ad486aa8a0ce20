"""femchute: finite-element simulation of rapid granular chute flow.

Regularised Bingham material, Taylor-Hood Q2-Q1 elements, a pressure-coupled Coulomb bed law
and a marker-and-cell free surface; a reformulation of the finite-difference MAC method of the
seed paper (docs/theory.md).
"""
__version__ = "0.2.0"
