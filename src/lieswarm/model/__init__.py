"""The problem description: agents, their formation graph and potentials, the optimal control problem."""
