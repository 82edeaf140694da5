"""Properties every group and algebra must have, written once and run over all of them."""

from __future__ import annotations

import casadi
import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from helpers import ALL_GROUPS, EXACT, EXPM, GROUP_IDS, SCALES, rotation_angle, sample_element, sample_tangent
from lieswarm.groups import SE3, SO3, CustomGroup

seeds = st.integers(min_value=0, max_value=2**32 - 1)
scales = st.sampled_from(SCALES)
groups = pytest.mark.parametrize("group", ALL_GROUPS, ids=GROUP_IDS)
# A custom group's exp and log are scipy's expm and logm, several times the cost of the closed
# forms: its sampled (hypothesis) properties run with the slow tests, its fixed checks always.
sampled_groups = pytest.mark.parametrize(
    "group",
    [
        pytest.param(group, id=group.name, marks=[pytest.mark.slow] if isinstance(group, CustomGroup) else [])
        for group in ALL_GROUPS
    ],
)


def close(actual, expected, tolerance, scale=1.0):
    actual = np.asarray(actual, dtype=float)
    expected = np.asarray(expected, dtype=float)
    assert np.all(np.isfinite(actual)), "NaN or inf"
    error = np.abs(actual - expected).max() if actual.size else 0.0
    assert error <= tolerance * max(1.0, scale), f"error {error:.3e} > {tolerance:g}"


# --- the algebra ----------------------------------------------------------------------------
@sampled_groups
@given(seed=seeds)
def test_bracket_is_antisymmetric_and_satisfies_jacobi(group, seed):
    algebra = group.algebra
    rng = np.random.default_rng(seed)
    x, y, z = (rng.normal(size=group.dimension) for _ in range(3))
    close(algebra.bracket(x, y), -algebra.bracket(y, x), EXACT)
    jacobi = (
        algebra.bracket(x, algebra.bracket(y, z))
        + algebra.bracket(y, algebra.bracket(z, x))
        + algebra.bracket(z, algebra.bracket(x, y))
    )
    close(jacobi, np.zeros(group.dimension), EXACT, scale=np.abs(x).max() * np.abs(y).max() * np.abs(z).max())


@sampled_groups
@given(seed=seeds)
def test_bracket_from_structure_constants_is_the_commutator(group, seed):
    rng = np.random.default_rng(seed)
    x, y = rng.normal(size=group.dimension), rng.normal(size=group.dimension)
    hx, hy = group.hat(x), group.hat(y)
    close(group.hat(group.algebra.bracket(x, y)), hx @ hy - hy @ hx, EXACT)


@sampled_groups
@given(seed=seeds)
def test_coadjoint_is_dual_to_adjoint(group, seed):
    # <ad*_xi mu, eta> = <mu, [xi, eta]> (theory §1).
    rng = np.random.default_rng(seed)
    xi, mu, eta = (rng.normal(size=group.dimension) for _ in range(3))
    algebra = group.algebra
    left = float(np.dot(algebra.ad_star(xi, mu), eta))
    right = float(np.dot(mu, algebra.bracket(xi, eta)))
    assert abs(left - right) <= EXACT * (1 + abs(right))


@sampled_groups
@given(seed=seeds, scale=scales)
def test_hat_and_vee_are_inverse(group, seed, scale):
    xi = sample_tangent(group, seed, scale)
    close(group.vee(group.hat(xi)), xi, EXACT, scale=np.abs(xi).max())


@groups
def test_trace_metric_is_the_gram_matrix_of_the_basis(group):
    metric = group.algebra.trace_metric
    expected = np.array([[np.trace(a.T @ b) for b in group.basis] for a in group.basis])
    close(metric, expected, EXACT)
    assert np.linalg.eigvalsh(metric).min() > 0


# --- exp and log ---------------------------------------------------------------------------------
@sampled_groups
@given(seed=seeds, scale=scales)
def test_closed_form_exp_equals_expm_of_hat(group, seed, scale):
    xi = sample_tangent(group, seed, scale)
    close(group.exp(xi), scipy.linalg.expm(group.hat(xi)), EXPM, scale=np.abs(xi).max())


@sampled_groups
@given(seed=seeds, scale=scales)
def test_log_of_exp_is_identity_inside_the_injectivity_domain(group, seed, scale):
    xi = sample_tangent(group, seed, scale)
    if rotation_angle(group, xi) >= np.pi - 1e-3:
        return
    close(group.log(group.exp(xi)), xi, EXPM, scale=np.abs(xi).max())


@sampled_groups
@given(seed=seeds, scale=scales)
def test_exp_of_log_is_identity(group, seed, scale):
    g = sample_element(group, seed, scale)
    close(group.exp(group.log(g)), g, EXPM, scale=np.abs(g).max())


@groups
def test_exp_and_log_at_the_identity(group):
    zero = np.zeros(group.dimension)
    close(group.exp(zero), group.identity(), 0.0)
    close(group.log(group.identity()), zero, 0.0)


# --- group axioms -----------------------------------------------------------------------------
@sampled_groups
@given(seed=seeds, scale=scales)
def test_group_axioms(group, seed, scale):
    a = sample_element(group, seed, scale)
    b = sample_element(group, seed + 1, 1.0)
    c = sample_element(group, seed + 2, 1.0)
    identity = group.identity()
    size = max(np.abs(a).max(), np.abs(b).max(), np.abs(c).max()) ** 3
    close(group.compose(group.compose(a, b), c), group.compose(a, group.compose(b, c)), EXACT, scale=size)
    close(group.compose(a, identity), a, EXACT)
    close(group.compose(a, group.inverse(a)), identity, EXACT, scale=np.abs(a).max() ** 2)
    close(group.compose(group.inverse(a), a), identity, EXACT, scale=np.abs(a).max() ** 2)


@sampled_groups
@given(seed=seeds, scale=scales)
def test_adjoint_conjugates_the_algebra(group, seed, scale):
    g = sample_element(group, seed, scale)
    xi = sample_tangent(group, seed + 3, 1.0)
    expected = group.vee(g @ group.hat(xi) @ np.linalg.inv(g))
    close(group.adjoint(g) @ xi, expected, EXACT, scale=np.abs(g).max() ** 2 * np.abs(xi).max())
    # Ad_g exp(xi) relation: g exp(xi) g^-1 = exp(Ad_g xi).
    close(group.exp(group.adjoint(g) @ xi), g @ group.exp(xi) @ np.linalg.inv(g), EXPM, scale=np.abs(g).max() ** 3)


@sampled_groups
@given(seed=seeds, scale=scales)
def test_pose_round_trip(group, seed, scale):
    g = sample_element(group, seed, scale)
    pose = np.asarray(group.to_pose(g))
    assert pose.shape == (group.pose_size,)
    close(group.from_pose(pose), g, EXACT, scale=np.abs(g).max())


# --- one formula, two kinds of number -------------------------------------------------------------
def _casadi_function(group, method, argument_shape):
    symbol = casadi.SX.sym("x", *argument_shape)
    return casadi.Function(method, [symbol], [getattr(group, method)(symbol)])


@groups
@pytest.mark.parametrize("method", ["exp", "log", "inverse", "adjoint", "to_pose", "from_pose"])
def test_casadi_evaluation_matches_numpy(group, method):
    shapes = {
        "exp": (group.dimension, 1),
        "log": (group.matrix_size, group.matrix_size),
        "inverse": (group.matrix_size, group.matrix_size),
        "adjoint": (group.matrix_size, group.matrix_size),
        "to_pose": (group.matrix_size, group.matrix_size),
        "from_pose": (group.pose_size, 1),
    }
    function = _casadi_function(group, method, shapes[method])
    for seed, scale in enumerate(SCALES):
        if scale > 1.0 and group.name.startswith("custom"):
            # The CasADi logm of a custom group is a series, exact near the identity only.
            continue
        xi = sample_tangent(group, seed, scale)
        g = group.exp(xi)
        argument = {"exp": xi, "from_pose": np.asarray(group.to_pose(g))}.get(method, g)
        if method == "log" and group.name.startswith("custom") and np.linalg.norm(g - np.eye(len(g))) > 0.1:
            continue
        expected = np.asarray(getattr(group, method)(argument), dtype=float)
        actual = np.asarray(function(argument), dtype=float).reshape(expected.shape)
        close(actual, expected, EXPM, scale=np.abs(expected).max())


@groups
def test_algebra_maps_match_between_numpy_and_casadi(group):
    rng = np.random.default_rng(7)
    xi_value, mu_value = rng.normal(size=group.dimension), rng.normal(size=group.dimension)
    xi, mu = casadi.SX.sym("xi", group.dimension), casadi.SX.sym("mu", group.dimension)
    algebra = group.algebra
    function = casadi.Function("maps", [xi, mu], [algebra.ad_star(xi, mu), algebra.bracket(xi, mu), algebra.hat(xi)])
    ad_star, bracket, hat = (np.asarray(value, dtype=float) for value in function(xi_value, mu_value))
    close(ad_star.ravel(), algebra.ad_star(xi_value, mu_value), EXACT)
    close(bracket.ravel(), algebra.bracket(xi_value, mu_value), EXACT)
    close(hat, algebra.hat(xi_value), EXACT)


@groups
@pytest.mark.parametrize("scale", [0.0, 1e-9, 1e-4, 0.05, 0.5])
def test_derivatives_are_finite_near_the_identity(group, scale):
    # The solvers differentiate exp and log at and near the identity (terminal residuals).
    if group.name.startswith("custom") and scale > 0.05:
        # A custom group's CasADi log is the series of log(I + X): its documented range
        # is near the identity (remainder ||X||^17/17); 0.5 is outside it.
        scale = 0.05
    xi = casadi.SX.sym("xi", group.dimension)
    g = casadi.SX.sym("g", group.matrix_size, group.matrix_size)
    exp_jacobian = casadi.Function("J", [xi], [casadi.jacobian(casadi.vec(group.exp(xi)), xi)])
    log_jacobian = casadi.Function("J", [g], [casadi.jacobian(group.log(g), g)])
    value = sample_tangent(group, 11, scale)
    assert np.all(np.isfinite(np.asarray(exp_jacobian(value))))
    jacobian = np.asarray(log_jacobian(group.exp(value)))
    assert np.all(np.isfinite(jacobian))
    # d log(exp(xi))/d xi = I: check through the chain rule at the sample.
    exp_j = np.asarray(exp_jacobian(value))
    log_j = np.asarray(log_jacobian(group.exp(value)))
    size = group.matrix_size
    # CasADi's vec and jacobian w.r.t. a matrix both use column-major order.
    close(log_j.reshape(group.dimension, size * size) @ exp_j, np.eye(group.dimension), 1e-7)


@settings(max_examples=25)
@given(seed=seeds)
def test_casadi_expm_matches_scipy(seed):
    from lieswarm.backend import CASADI

    rng = np.random.default_rng(seed)
    matrix = rng.normal(size=(4, 4)) * rng.uniform(0.0, 3.0)
    symbol = casadi.SX.sym("a", 4, 4)
    function = casadi.Function("expm", [symbol], [CASADI.expm(symbol)])
    close(np.asarray(function(matrix)), scipy.linalg.expm(matrix), 1e-11, scale=np.abs(scipy.linalg.expm(matrix)).max())


# --- the cut locus θ = π of SO(3) and SE(3) ------------------------------------------------------
# The logarithm at θ = π is well conditioned when the axis comes from the symmetric part of R and
# the angle from atan2: 20 000 samples within 1e-6 of π gave errors of at most 2.2e-15 (10 ulp of
# the O(1) entries) for exp∘log, log∘exp, the closed form against expm and the CasADi forms
# against NumPy. 1e-13 leaves a 45x margin; a formula that divides by sin θ misses it by far
# (its error grows as ε/δ, 1e-10 at δ = 1e-6).
NEAR_PI = 1e-13
# Below this distance from π the skew part of R (of size sin δ ≈ δ) is at roundoff: rotations
# by π about ±axis are then the same element to working precision, and log may return either.
AXIS_SIGN_LOST = 1e-14

rotation_groups = pytest.mark.parametrize("group", [SO3(), SE3()], ids=["SO3", "SE3"])
distances_to_pi = st.one_of(st.just(0.0), st.floats(min_value=-14.0, max_value=-6.0).map(lambda power: 10.0**power))


def near_pi(group, seed: int, distance: float, side: int = -1) -> np.ndarray:
    """A tangent vector of rotation angle ``π + side·distance`` about a random axis (SE(3): and
    a random N(0, 1) translation part)."""
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=3)
    xi = rng.normal(size=group.dimension)
    xi[:3] = (np.pi + side * distance) * axis / np.linalg.norm(axis)
    return xi


@rotation_groups
@given(seed=seeds, distance=distances_to_pi, side=st.sampled_from([-1, 1]))
def test_exp_of_log_is_identity_at_the_cut_locus(group, seed, distance, side):
    g = group.exp(near_pi(group, seed, distance, side))
    close(group.exp(group.log(g)), g, NEAR_PI, scale=np.abs(g).max())


@rotation_groups
@given(seed=seeds, distance=distances_to_pi, side=st.sampled_from([-1, 1]))
def test_closed_form_exp_equals_expm_at_the_cut_locus(group, seed, distance, side):
    xi = near_pi(group, seed, distance, side)
    close(group.exp(xi), scipy.linalg.expm(group.hat(xi)), NEAR_PI, scale=np.abs(xi).max())


@rotation_groups
@given(seed=seeds, distance=distances_to_pi)
def test_log_of_exp_is_identity_just_inside_the_cut_locus(group, seed, distance):
    xi = near_pi(group, seed, distance)
    log = group.log(group.exp(xi))
    if distance >= AXIS_SIGN_LOST:
        close(log, xi, NEAR_PI, scale=np.abs(xi).max())
    else:
        # Either axis: the angle is π all the same.
        assert abs(np.linalg.norm(log[:3]) - np.pi) <= NEAR_PI * np.pi


@rotation_groups
@given(seed=seeds, distance=st.floats(min_value=-12.0, max_value=-6.0).map(lambda power: 10.0**power))
def test_log_just_beyond_the_cut_locus_is_the_principal_rotation(group, seed, distance):
    # θ = π + δ is the rotation by π - δ about the opposite axis.
    xi = near_pi(group, seed, distance, side=+1)
    angle = np.pi + distance
    close(group.log(group.exp(xi))[:3], xi[:3] * (1 - 2 * np.pi / angle), NEAR_PI, scale=np.pi)


@rotation_groups
@given(seed=seeds, distance=distances_to_pi)
def test_adjoint_conjugates_the_algebra_at_the_cut_locus(group, seed, distance):
    g = group.exp(near_pi(group, seed, distance))
    xi = sample_tangent(group, seed + 1, 1.0)
    expected = group.vee(g @ group.hat(xi) @ np.linalg.inv(g))
    close(group.adjoint(g) @ xi, expected, NEAR_PI, scale=np.abs(g).max() ** 2 * np.abs(xi).max())


@rotation_groups
@settings(max_examples=25)
@given(seed=seeds, distance=distances_to_pi, side=st.sampled_from([-1, 1]))
def test_casadi_exp_and_log_agree_with_numpy_at_the_cut_locus(group, seed, distance, side):
    xi = near_pi(group, seed, distance, side)
    g = group.exp(xi)
    exp = np.asarray(_casadi_function(group, "exp", (group.dimension, 1))(xi), dtype=float)
    close(exp, g, NEAR_PI, scale=np.abs(xi).max())
    log = np.asarray(_casadi_function(group, "log", g.shape)(g), dtype=float).ravel()
    close(group.exp(log), g, NEAR_PI, scale=np.abs(g).max())
