"""Facts about particular groups that theory §1 and §3 fix."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from helpers import EXACT
from lieswarm.groups import SE2, SE3, SO3, CustomGroup, MatrixLieAlgebra


def test_se2_structure_constants_follow_the_paper():
    algebra = SE2().algebra
    e1, e2, e3 = np.eye(3)
    np.testing.assert_allclose(algebra.bracket(e1, e2), e3, atol=EXACT)  # [E1, E2] = E3
    np.testing.assert_allclose(algebra.bracket(e3, e1), e2, atol=EXACT)  # [E3, E1] = E2
    np.testing.assert_allclose(algebra.bracket(e2, e3), 0 * e1, atol=EXACT)  # [E2, E3] = 0
    assert algebra.structure_constants[2, 0, 1] == 1.0
    assert algebra.structure_constants[1, 2, 0] == 1.0


def test_se2_unicycle_splitting_holds():
    report = SE2().algebra.check_splitting([0, 1])
    assert report.holds
    assert report.unactuated == (2,)


def test_so3_two_axes_splitting_holds():
    assert SO3().algebra.check_splitting([0, 1]).holds


def test_se3_with_all_rotations_actuated_fails_and_names_the_inclusion():
    report = SE3().algebra.check_splitting([0, 1, 2, 3])
    assert not report.holds
    # [E1, E2] = E3 stays in r: [r, r] ⊆ s fails; [E5, E1] = E6 leaves r: [s, r] ⊆ r fails.
    assert "[r,r]⊆s" in report.failed_inclusions
    assert "[s,r]⊆r" in report.failed_inclusions
    assert "[s,s]⊆s" not in report.failed_inclusions
    assert any("[E1, E2] has a component along E3" in line for line in report.failures)


def test_trace_metric_values_of_theory_section_2():
    np.testing.assert_allclose(SE2().algebra.trace_metric[np.ix_([0, 1], [0, 1])], np.diag([2.0, 1.0]))
    np.testing.assert_allclose(SE3().algebra.trace_metric[np.ix_([0, 1, 2, 3], [0, 1, 2, 3])], np.diag([2.0, 2, 2, 1]))


@given(seed=st.integers(0, 2**32 - 1))
def test_paper_frobenius_form_equals_squared_distance_minus_d_squared(seed):
    # ||ψ(g_j) g_i||_F² - (d² + 3) = |p_i - p_j|² - d², with ψ(g) the translation by -p (theory §3).
    rng = np.random.default_rng(seed)
    group = SE2()
    pose_i, pose_j = rng.normal(scale=3.0, size=3), rng.normal(scale=3.0, size=3)
    d = rng.uniform(0.1, 2.0)
    g_i, g_j = group.from_pose(pose_i), group.from_pose(pose_j)
    psi = np.eye(3)
    psi[:2, 2] = -group.translation(g_j)
    frobenius_form = np.linalg.norm(psi @ g_i, "fro") ** 2 - (d**2 + 3)
    phi = np.sum((pose_i[:2] - pose_j[:2]) ** 2) - d**2
    assert abs(frobenius_form - phi) <= 1e-9 * (1 + abs(phi))


def test_so3_position_is_the_pointing_direction():
    group = SO3()
    g = group.exp(np.array([0.0, 0.0, np.pi / 2]))
    np.testing.assert_allclose(group.position(g), [0.0, 1.0, 0.0], atol=EXACT)
    with pytest.raises(TypeError, match="no translation"):
        group.translation(g)


def test_quaternion_convention_is_scalar_first():
    group = SO3()
    half = np.pi / 4
    g = group.from_pose(np.array([np.cos(half), 0.0, 0.0, np.sin(half)]))  # 90° about z
    np.testing.assert_allclose(g, group.exp(np.array([0, 0, np.pi / 2])), atol=EXACT)
    assert group.validate_pose(np.array([1.0, 0, 0, 2e-3])) is not None  # norm 1 + 2e-6
    assert group.validate_pose(np.array([1.0, 0, 0, 0])) is None


def test_algebra_rejects_bases_that_are_not_algebras():
    with pytest.raises(ValueError, match="linearly independent"):
        MatrixLieAlgebra(np.array([np.eye(2), 2 * np.eye(2)]))
    not_closed = np.array([[[0.0, 1.0], [0.0, 0.0]], [[0.0, 0.0], [1.0, 0.0]]])
    with pytest.raises(ValueError, match="not closed"):
        MatrixLieAlgebra(not_closed)


def test_custom_group_gets_translation_position_when_affine():
    se2_by_matrices = CustomGroup(SE2().basis, name="se2-matrices", default_actuated=(0, 1))
    assert se2_by_matrices.position_dimension == 2
    g = SE2().from_pose(np.array([1.0, 2.0, 0.3]))
    np.testing.assert_allclose(se2_by_matrices.position(g), [1.0, 2.0])
    np.testing.assert_allclose(
        se2_by_matrices.exp(np.array([0.3, 1.0, -0.5])), SE2().exp(np.array([0.3, 1.0, -0.5])), atol=1e-12
    )


def test_guesses_move_positions_only_where_they_are_translations():
    # lieswarm.guesses.core writes moved positions into the translation column: only where that column
    # is the position (not SO(3)'s pointing direction, nor a custom group's own position map).
    lever = CustomGroup(SE2().basis, name="lever", position=lambda g: g[:2, 2] + 0.5 * g[:2, 0], position_dimension=2)
    rotations = CustomGroup(SO3().basis, name="rotations")
    assert SE2().positions_are_translations and SE3().positions_are_translations
    assert CustomGroup(SE2().basis, name="se2-matrices").positions_are_translations
    assert not SO3().positions_are_translations and not lever.positions_are_translations
    assert not rotations.positions_are_translations
