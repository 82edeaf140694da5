"""The solvers: direct (exact-group NLP), indirect (Euler–Poincaré BVP), prioritized."""
