"""Roundabout guesses: the whole team turning one way around its centre."""

from __future__ import annotations

import numpy as np

from lieswarm.guesses.guess import Guess, positions_of
from lieswarm.guesses.paths import geodesic_guess, lift_positions
from lieswarm.model.problem import FormationProblem

__all__ = ["roundabout_guess"]


def roundabout_guess(
    problem: FormationProblem, times: np.ndarray, direction: int = 1, radius_fraction: float = 1.0
) -> Guess:
    """Every planar agent turns the same way around the team's centre (``direction`` ±1).

    Positions are interpolated in polar coordinates about the centroid of the starts and goals,
    with the angle unwrapped to go ``direction``-wise; a robust guess for swaps through a centre.
    """
    base = geodesic_guess(problem, times)
    positions = positions_of(problem, base.configurations)
    # Planar agents only: pointing directions or 3-D positions of other agents stay on their
    # geodesics (a team of SE(2) and SO(3) agents without barriers between the kinds).
    points = [p for p in positions if p is not None and p.shape[1] == 2]
    if not points:
        return Guess(base.configurations, "geodesic")
    centre = np.mean([np.vstack([p[0], p[-1]]) for p in points], axis=(0, 1))
    fractions = (times - times[0]) / (times[-1] - times[0])
    configurations = []
    for agent, path, position in zip(problem.agents, base.configurations, positions, strict=True):
        if position is None or position.shape[1] != 2:
            configurations.append(path)
            continue
        start, goal = position[0] - centre, position[-1] - centre
        radius_start, radius_goal = np.linalg.norm(start), np.linalg.norm(goal)
        angle_start = np.arctan2(start[1], start[0])
        sweep = (np.arctan2(goal[1], goal[0]) - angle_start) % (2 * np.pi)
        if direction < 0:
            sweep = sweep - 2 * np.pi
        if abs(sweep) < 1e-9:
            configurations.append(path)
            continue
        radius = (radius_start + (radius_goal - radius_start) * fractions) * (
            1.0 - (1.0 - radius_fraction) * np.sin(np.pi * fractions) ** 2
        )
        # Smoothstep in the angle: the motion starts and ends radially, like the geodesic.
        angle = angle_start + sweep * (3 * fractions**2 - 2 * fractions**3)
        new = centre + radius[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
        configurations.append(lift_positions(agent.group, path, new, times))
    return Guess(configurations, f"roundabout({'+' if direction > 0 else '-'})")
