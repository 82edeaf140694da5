"""Scalar coefficient functions of the closed-form exp and log, as functions of θ².

Each is written in a cancellation-free form where one exists, with a Taylor branch near
zero. Where cancellation cannot be avoided (``C`` and ``D``) the Taylor branch is kept
up to θ² = 0.05: there the series (to θ⁸) is truncated at < 1e-16 relative, and the exact
form beyond it loses at most 6·eps/θ² ≈ 3e-14 relative.
"""

from __future__ import annotations

# For the cancellation-free forms the branch only guards the 0/0 at θ = 0; series to θ⁶
# are exact to roundoff for θ² < 1e-6.
_GUARD = 1e-6
# For the forms with unavoidable cancellation (see the module docstring).
_CANCELLATION = 0.05


def sin_over_angle(xp, s):
    """A = sin θ / θ."""
    return xp.series_branch(
        s,
        lambda q: xp.sin(xp.sqrt(q)) / xp.sqrt(q),
        lambda q: 1.0 - q / 6.0 + q * q / 120.0 - q * q * q / 5040.0,
        _GUARD,
    )


def one_minus_cos_over_angle_squared(xp, s):
    """B = (1 - cos θ)/θ², as ½ (sin(θ/2)/(θ/2))², which has no cancellation."""

    def exact(q):
        half = xp.sqrt(q) / 2.0
        ratio = xp.sin(half) / half
        return 0.5 * ratio * ratio

    return xp.series_branch(s, exact, lambda q: 0.5 - q / 24.0 + q * q / 720.0 - q * q * q / 40320.0, _GUARD)


def angle_minus_sin_over_angle_cubed(xp, s):
    """C = (θ - sin θ)/θ³."""
    return xp.series_branch(
        s,
        lambda q: (xp.sqrt(q) - xp.sin(xp.sqrt(q))) / (q * xp.sqrt(q)),
        lambda q: 1.0 / 6.0 - q / 120.0 + q**2 / 5040.0 - q**3 / 362880.0 + q**4 / 39916800.0,
        _CANCELLATION,
    )


def se3_log_coefficient(xp, s):
    """D = (1 - A/(2B))/θ², the W² coefficient of V⁻¹ in the SE(3) log."""

    def exact(q):
        return (1.0 - sin_over_angle(xp, q) / (2.0 * one_minus_cos_over_angle_squared(xp, q))) / q

    return xp.series_branch(
        s,
        exact,
        lambda q: 1.0 / 12.0 + q / 720.0 + q**2 / 30240.0 + q**3 / 1209600.0 + q**4 / 47900160.0,
        _CANCELLATION,
    )


def half_angle_cot(xp, s):
    """α = (θ/2) cot(θ/2), the diagonal of V⁻¹ in the SE(2) log."""

    def exact(q):
        half = xp.sqrt(q) / 2.0
        return half * xp.cos(half) / xp.sin(half)

    return xp.series_branch(s, exact, lambda q: 1.0 - q / 12.0 - q * q / 720.0 - q * q * q / 30240.0, _GUARD)


def angle_over_sin(xp, sin_squared, cos):
    """θ / sin θ from sin² θ and cos θ (θ = atan2(sin, cos)), for the SO(3) log."""
    return xp.series_branch(
        sin_squared,
        lambda q: xp.atan2(xp.sqrt(q), cos) / xp.sqrt(q),
        lambda q: 1.0 + q / 6.0 + 3.0 * q * q / 40.0 + 5.0 * q * q * q / 112.0,
        _GUARD,
    )
