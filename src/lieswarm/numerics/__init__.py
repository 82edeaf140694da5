"""Numerical building blocks shared by the solvers: the state layout, potentials and their forces, windings."""
