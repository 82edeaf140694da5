"""Built transcriptions, cached per problem structure and solver settings.

A new start, goal, horizon, safety distance or σ reuses the NLP built for the structure (they
are NLP parameters); so do the transcriptions of one structure on several grids for their stage
functions (:func:`~lieswarm.solvers.nlp.transcription.shared_stages`).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass

from lieswarm.model.problem import FormationProblem
from lieswarm.solvers.nlp.pairwise import PairwiseTranscription
from lieswarm.solvers.nlp.settings import IPOPT, NlpSettings
from lieswarm.solvers.nlp.transcription import DirectTranscription, Transcription, clear_stages, remember
from lieswarm.solvers.options import DirectOptions

__all__ = ["clear_cache", "transcription_for"]


@dataclass(frozen=True)
class _Key:
    structure: tuple
    intervals: int
    solver: str
    derivatives: str
    settings: tuple
    grading: float = 0.0


_CACHE: OrderedDict[_Key, Transcription] = OrderedDict()


def transcription_for(
    problem: FormationProblem,
    options: DirectOptions,
    *,
    warm: bool = False,
    free: Sequence[int] | None = None,
    selection: frozenset | None = None,
    row_selection: frozenset | None = None,
) -> tuple[Transcription, bool]:
    """The cached transcription for this structure, building it if needed; and whether it was.

    ``options`` gives the grid, the NLP solver and its settings (``derivatives`` resolved:
    ``"structured"``, ``"automatic"`` or ``"pairwise"``); ``warm`` sets IPOPT's warm-start
    options. ``"pairwise"`` builds the mapped-pair transcription
    (:class:`~lieswarm.solvers.nlp.pairwise.PairwiseTranscription`), whose Hessian holds the
    ``selection`` of (pair, knot) entries (``None``: all, exact) and whose rows ``φ ≥ ε`` are
    those of ``row_selection``; the others build a
    :class:`~lieswarm.solvers.nlp.transcription.DirectTranscription`.
    """
    free = tuple(range(problem.size)) if free is None else tuple(free)
    intervals, solver, derivatives = options.intervals, options.solver, options.derivatives
    settings = NlpSettings(options.tolerance, options.max_iterations, warm, options.solver_options)
    key = _Key(
        (problem.structure_key(), free, selection, row_selection),
        intervals,
        solver,
        derivatives,
        settings.key(),
        float(options.grading),
    )
    if derivatives == "pairwise" and solver != IPOPT:
        raise ValueError("derivatives: 'pairwise' works with the ipopt solver only")
    if derivatives == "pairwise" and options.grading:
        raise ValueError("grading: the pairwise transcription has uniform grids only")

    def build() -> Transcription:
        if derivatives == "pairwise":
            return PairwiseTranscription(
                problem, intervals, settings=settings, free=free, selection=selection, row_selection=row_selection
            )
        return DirectTranscription(
            problem, intervals, solver, derivatives=derivatives, settings=settings, free=free, grading=options.grading
        )

    return remember(_CACHE, key, build)


def clear_cache() -> None:
    """Forget every built solver and stage function (for benchmarks that time cold builds)."""
    _CACHE.clear()
    clear_stages()
