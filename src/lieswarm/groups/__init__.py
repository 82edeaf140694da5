"""Matrix Lie groups and their algebras in coefficient form (theory §1)."""

from lieswarm.groups._algebra import MatrixLieAlgebra as MatrixLieAlgebra
from lieswarm.groups._algebra import SplittingReport as SplittingReport
from lieswarm.groups._base import MatrixLieGroup as MatrixLieGroup
from lieswarm.groups.custom import CustomGroup as CustomGroup
from lieswarm.groups.se2 import SE2 as SE2
from lieswarm.groups.se3 import SE3 as SE3
from lieswarm.groups.so3 import SO3 as SO3

#: The built-in groups, by the names scenario files use.
GROUPS: dict[str, type[MatrixLieGroup]] = {"SE2": SE2, "SO3": SO3, "SE3": SE3}


def group_by_name(name: str) -> MatrixLieGroup:
    """An instance of a built-in group, e.g. ``group_by_name("SE2")``."""
    try:
        return GROUPS[name]()
    except KeyError:
        raise ValueError(f"group: expected one of {', '.join(GROUPS)}, got {name!r}") from None
