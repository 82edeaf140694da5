"""The reduced equations of every agent, derived symbolically with SymPy (theory §5).

Nothing here is typed by hand: the coadjoint terms come from the structure constants computed
from the basis matrices, the mass matrix from the agent's metric, and the forces from the same
potential code the solvers use, evaluated on SymPy symbols, through the one force formula
:func:`~lieswarm.numerics.forces.left_trivialised_force` (the left-trivialised differential along
``g_i ↦ g_i exp(ε E_a)``, with the matrix entries of ``g_i`` as coordinates).

Where the Proposition's splitting holds the equations are given in the paper's ``(u, λ)``
form; otherwise in the general form ``μ̇ = ad*_u μ + F`` with ``u = M⁻¹ μ|𝔯``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np
import sympy
from sympy.printing.latex import LatexPrinter
from sympy.printing.str import StrPrinter

from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.forces import entry_matrix, left_trivialised_force

__all__ = ["AgentEquations", "derive", "render_latex", "render_text"]

_SUPERSCRIPTS = str.maketrans("0123456789", "⁰¹²³⁴⁵⁶⁷⁸⁹")
_SUBSCRIPTS = str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉")
_DOT = "\u0307"


#: Agent names go into \mathrm{...}: LaTeX's special characters are escaped there.
_LATEX_ESCAPES = {
    "\\": r"\backslash{}",
    "_": r"\_",
    "&": r"\text{\&}",
    "%": r"\%",
    "#": r"\#",
    "$": r"\$",
    "{": r"\{",
    "}": r"\}",
    "^": r"\hat{}",
    "~": r"\sim{}",
    " ": r"\ ",
}


def _latex_text(name: str) -> str:
    """``name`` safe inside ``\\mathrm{}`` (LaTeX and matplotlib's mathtext)."""
    return "".join(_LATEX_ESCAPES.get(character, character) for character in name)


def _rational(value: float):
    return sympy.nsimplify(float(value), rational=True, tolerance=1e-12)


def _exact(expression):
    """``expression`` expanded, with its float constants made rational."""
    return sympy.nsimplify(sympy.expand(expression), rational=True)


@dataclass
class AgentEquations:
    """One agent's equations: ``lhs[k] = rhs[k] + forces[k]`` (``forces[k]`` may be 0)."""

    name: str
    group: str
    form: str  # "splitting" or "general"
    note: str
    lhs: list = field(default_factory=list)
    rhs: list = field(default_factory=list)
    forces: list = field(default_factory=list)  # symbol or 0, per equation
    force_definitions: dict = field(default_factory=dict)  # symbol -> expression
    margin_definitions: dict = field(default_factory=dict)  # φ symbol -> expression
    latex_names: dict = field(default_factory=dict)  # symbol -> LaTeX
    symbol_notes: list = field(default_factory=list)  # what the configuration symbols stand for

    def equations(self) -> list[sympy.Eq]:
        return [sympy.Eq(lhs, rhs + force) for lhs, rhs, force in zip(self.lhs, self.rhs, self.forces, strict=True)]


def _pose_symbols(agent, tag: str):
    labels = {"theta": "theta"}
    return sympy.Matrix(
        [sympy.Symbol(f"{labels.get(label, label)}_{tag}", real=True) for label in agent.group.pose_labels]
    )


def _configuration(agent, tag: str):
    """Agent ``tag``'s configuration as a symbolic matrix.

    SE(2) keeps its pose (x, y, θ). A rotation given by a quaternion is written with the entries
    of its matrix instead, ``rij_tag`` = (R_tag)_ij: the forces are then short polynomials in
    the body axes (the columns of R) rather than quartics in quaternion components.
    """
    pose = _pose_symbols(agent, tag)
    # Pose maps are written with float constants (SO(3)'s 1 - 2(y² + z²)): make them rational
    # here, on small entries, rather than on the expanded forces.
    matrix = sympy.Matrix(agent.group.from_pose(pose)).applyfunc(_exact)
    quaternion = {symbol for symbol, label in zip(pose, agent.group.pose_labels, strict=True) if label.startswith("q")}
    if not quaternion:
        return matrix
    for row in range(matrix.rows):
        for column in range(matrix.cols):
            symbols = matrix[row, column].free_symbols
            if symbols and symbols <= quaternion:
                matrix[row, column] = sympy.Symbol(f"r{row + 1}{column + 1}_{tag}", real=True)
    return matrix


def _force_expressions(problem: FormationProblem, index: int):
    """``(F_i)_a`` for every basis direction ``a`` of agent ``index``, one term per potential term
    (each interaction of the agent, then each obstacle acting on it, theory §9).

    Returns ``(terms, margins)``: ``terms[a]`` lists the simplified contribution of each
    term, written with the symbol of its barrier's margin where there is one (``φ_i,j`` of a
    pair, ``ψ_i,o`` of an obstacle); ``margins`` maps those symbols to their expressions.
    """
    agent = problem.agents[index]
    configurations = {k: _configuration(problem.agents[k], problem.agents[k].name) for k in range(problem.size)}
    size = agent.group.matrix_size
    # The potential on a matrix of free entries: its entry gradient, taken at the agent's
    # configuration, gives the force through the one formula (the entries as coordinates).
    entries = sympy.Matrix(size, size, lambda i, j: sympy.Dummy(f"g{i}{j}"))
    at_configuration = dict(zip(entries, configurations[index], strict=True))
    terms: list[list] = [[] for _ in range(agent.group.dimension)]
    margins: dict = {}
    for item in problem.potential_terms:
        if index not in item.members:
            continue
        potential = item.potential
        symbolic = potential.substitute([_rational(getattr(potential, name)) for name in potential.parameter_fields])
        groups = [problem.agents[member].group for member in item.members]
        margin_symbol = None
        margin_expression = None
        if potential.is_barrier:
            # Rational, so that it matches the forces' rational denominators and prints cleanly.
            margin_expression = _exact(
                item.margin([configurations[member] for member in item.members], groups, symbolic)
            )
            margin_symbol = sympy.Symbol(_margin_name(problem, item))
            margins[margin_symbol] = margin_expression
        free = dict(configurations)
        free[index] = entries
        value = item.value([free[member] for member in item.members], groups, symbolic)
        gradient = sympy.Matrix([sympy.diff(value, entry) for entry in entries]).xreplace(at_configuration)
        force = left_trivialised_force(gradient, configurations[index], agent.group, entry_matrix(agent.group))
        for a in range(agent.group.dimension):
            terms[a].append(_simplify(force[a], margin_expression, margin_symbol))
    return terms, margins


def _margin_name(problem: FormationProblem, item) -> str:
    """``φ_i,j`` for a pair's barrier, ``ψ_i,o`` (agent, obstacle) for an obstacle's."""
    if len(item.members) == 2:
        return f"φ_{problem.agents[item.first].name},{problem.agents[item.second].name}"
    return f"ψ_{problem.agents[item.agent].name},{problem.obstacles[item.obstacle].name}"


def _simplify(expression, margin=None, symbol=None):
    """Simplify one interaction's force; powers of the margin become powers of ``φ``."""
    if expression == 0:
        return sympy.Integer(0)
    # Combine before expanding: a potential's derivative is already one fraction (for a
    # barrier, -σ φ' / (2 φ²)); expanding it first makes together() work on a huge sum.
    numerator, denominator = sympy.fraction(sympy.together(expression))
    numerator = _exact(numerator)
    rebuilt = sympy.Integer(1)
    # The denominator comes out as a product of powers: match each base with the margin (up to
    # a constant factor) without expanding the product, which would take factoring it back.
    for factor in sympy.Mul.make_args(denominator):
        base, exponent = factor.as_base_exp()
        base = _exact(base)
        if margin is not None and not base.is_number:
            ratio = sympy.cancel(base / margin)
            if ratio.is_number:
                base = ratio * symbol
        rebuilt *= base**exponent
    denominator = rebuilt
    if margin is None:
        # No barrier symbol to keep: let common factors cancel.
        numerator, denominator = sympy.fraction(sympy.cancel(numerator / denominator))
    numerator = sympy.factor(sympy.simplify(sympy.expand_trig(numerator)))
    return numerator / denominator


def _force_symbols(force_terms: list[list], latex: dict) -> tuple[list, dict]:
    """One symbol ``F_a`` per direction with a nonzero force (0 otherwise), and their definitions
    (the sum of the interactions' terms); adds their LaTeX names to ``latex``."""
    force_symbols = []
    definitions = {}
    for a, terms in enumerate(force_terms):
        nonzero = [term for term in terms if term != 0]
        if not nonzero:
            force_symbols.append(sympy.Integer(0))
        else:
            symbol = sympy.Symbol(f"F{str(a + 1).translate(_SUBSCRIPTS)}")
            latex[symbol] = f"F_{{{a + 1}}}"
            force_symbols.append(symbol)
            definitions[symbol] = sympy.Add(*nonzero, evaluate=False) if len(nonzero) > 1 else nonzero[0]
    return force_symbols, definitions


def _configuration_names(definitions: dict, margin_definitions: dict, latex: dict) -> list[str]:
    """LaTeX names of the margin and configuration symbols in the definitions, added to
    ``latex``; returns the notes on what rotation-entry symbols stand for."""
    for symbol in margin_definitions:
        letter = "\\varphi" if symbol.name.startswith("φ_") else "\\psi"
        first, second = symbol.name[2:].split(",", 1)
        latex[symbol] = f"{letter}_{{\\mathrm{{{_latex_text(first)}}},\\mathrm{{{_latex_text(second)}}}}}"
    owners = set()
    for name in {
        str(s)
        for expression in list(definitions.values()) + list(margin_definitions.values())
        for s in expression.free_symbols
    }:
        if name.startswith(("theta_", "x_", "y_", "z_", "q")) and "_" in name:
            label, owner = name.split("_", 1)
            base = {"theta": "\\theta"}.get(label, label)
            latex[sympy.Symbol(name, real=True)] = f"{base}_{{\\mathrm{{{_latex_text(owner)}}}}}"
        elif re.fullmatch(r"r[1-3][1-3]_.+", name):
            label, owner = name.split("_", 1)
            latex[sympy.Symbol(name, real=True)] = f"r^{{\\mathrm{{{_latex_text(owner)}}}}}_{{{label[1:]}}}"
            owners.add(owner)
    symbol_notes = [
        f"rij_{owner} = (R_{owner})_ij, the rotation matrix of agent {owner} (its columns are the body axes in world axes)"
        for owner in sorted(owners)
    ]
    return symbol_notes


def _control_symbols(actuated: list[int], unactuated: list[int]):
    """Symbols ``u^a``, ``u̇^a`` (actuated ``a``) and ``λ^b``, ``λ̇^b`` (the others; plain ``λ`` when
    there is one), by direction, and their LaTeX names."""
    u_symbols = {a: sympy.Symbol(f"u{str(a + 1).translate(_SUPERSCRIPTS)}") for a in actuated}
    u_dots = {a: sympy.Symbol(f"u{_DOT}{str(a + 1).translate(_SUPERSCRIPTS)}") for a in actuated}
    single = len(unactuated) == 1
    lambda_symbols = {b: sympy.Symbol("λ" if single else f"λ{str(b + 1).translate(_SUPERSCRIPTS)}") for b in unactuated}
    lambda_dots = {
        b: sympy.Symbol(f"λ{_DOT}" if single else f"λ{_DOT}{str(b + 1).translate(_SUPERSCRIPTS)}") for b in unactuated
    }
    latex = {}
    for a in actuated:
        latex[u_symbols[a]] = f"u^{{{a + 1}}}"
        latex[u_dots[a]] = f"\\dot{{u}}^{{{a + 1}}}"
    for b in unactuated:
        latex[lambda_symbols[b]] = "\\lambda" if single else f"\\lambda^{{{b + 1}}}"
        latex[lambda_dots[b]] = "\\dot{\\lambda}" if single else f"\\dot{{\\lambda}}^{{{b + 1}}}"
    return u_symbols, u_dots, lambda_symbols, lambda_dots, latex


def derive(problem: FormationProblem, index: int) -> AgentEquations:
    """The reduced equations of agent ``index``."""
    agent = problem.agents[index]
    group = agent.group
    algebra = group.algebra
    dimension = group.dimension
    actuated = list(agent.actuated)
    unactuated = [a for a in range(dimension) if a not in actuated]
    constants = np.vectorize(_rational, otypes=[object])(algebra.structure_constants)
    metric = sympy.Matrix(agent.metric_matrix.tolist()).applyfunc(_rational)

    def ad_star(xi, mu):
        # (ad*_ξ μ)_b = sum_{a,k} ξ^a c^k_ab μ_k (theory §1).
        return [
            sympy.expand(sum(xi[a] * constants[k, a, b] * mu[k] for a in range(dimension) for k in range(dimension)))
            for b in range(dimension)
        ]

    u_symbols, u_dots, lambda_symbols, lambda_dots, latex = _control_symbols(actuated, unactuated)

    force_terms, margin_definitions = _force_expressions(problem, index)
    force_symbols, definitions = _force_symbols(force_terms, latex)
    symbol_notes = _configuration_names(definitions, margin_definitions, latex)

    xi = [u_symbols.get(a, 0) for a in range(dimension)]
    result = AgentEquations(
        name=agent.name,
        group=group.name,
        form="",
        note="",
        latex_names=latex,
        force_definitions=definitions,
        symbol_notes=symbol_notes,
    )
    result.margin_definitions = margin_definitions
    if agent.splitting.holds:
        result.form = "splitting"
        result.note = "the Proposition's splitting holds: the paper's (u, λ) form"
        lam = [lambda_symbols.get(a, 0) for a in range(dimension)]
        momentum_vector = metric * sympy.Matrix([u_symbols[a] for a in actuated])
        momentum = [0] * dimension
        for k, a in enumerate(actuated):
            momentum[a] = momentum_vector[k]
        ad_lambda = ad_star(xi, lam)
        ad_momentum = ad_star(xi, momentum)
        udot_vector = sympy.Matrix([u_dots[a] for a in actuated])
        lhs_vector = metric * udot_vector
        for k, a in enumerate(actuated):
            result.lhs.append(sympy.expand(lhs_vector[k]))
            result.rhs.append(ad_lambda[a])
            result.forces.append(force_symbols[a])
        for b in unactuated:
            result.lhs.append(lambda_dots[b])
            result.rhs.append(ad_momentum[b])
            result.forces.append(force_symbols[b])
    else:
        result.form = "general"
        result.note = "the splitting does not hold (" + "; ".join(agent.splitting.failures) + "): μ' = ad*_u μ + F"
        mu = [sympy.Symbol(f"μ{str(a + 1).translate(_SUBSCRIPTS)}") for a in range(dimension)]
        mu_dots = [sympy.Symbol(f"μ{_DOT}{str(a + 1).translate(_SUBSCRIPTS)}") for a in range(dimension)]
        for a in range(dimension):
            latex[mu[a]] = f"\\mu_{{{a + 1}}}"
            latex[mu_dots[a]] = f"\\dot{{\\mu}}_{{{a + 1}}}"
        inverse = metric.inv()
        controls = inverse * sympy.Matrix([mu[a] for a in actuated])
        for k, a in enumerate(actuated):
            # The control law u = M⁻¹ μ|𝔯, written as equations of the form u^a = ....
            result.lhs.append(u_symbols[a])
            result.rhs.append(sympy.expand(controls[k]))
            result.forces.append(sympy.Integer(0))
        coadjoint = ad_star(xi, mu)
        for a in range(dimension):
            result.lhs.append(mu_dots[a])
            result.rhs.append(coadjoint[a])
            result.forces.append(force_symbols[a])
    return result


def _index_key(symbol) -> tuple:
    """Sort factors like the theory writes them: u¹ before u² before λ."""
    name = str(symbol)
    digits = name.translate(str.maketrans("⁰¹²³⁴⁵⁶⁷⁸⁹₀₁₂₃₄₅₆₇₈₉", "01234567890123456789"))
    order = {"u": 0, "λ": 1, "μ": 2, "F": 3}
    return (order.get(name[0], 4), digits)


class _Printer(StrPrinter):
    """Juxtaposed products in theory order, Unicode powers and minus signs, a/b for quotients."""

    def _print_Mul(self, expression):
        coefficient, factors = expression.as_coeff_mul()
        numerator = [f for f in factors if not (f.is_Pow and f.exp.is_negative)]
        denominator = [f.base ** (-f.exp) for f in factors if f.is_Pow and f.exp.is_negative]
        text = self._juxtapose(sorted(numerator, key=self._key))
        sign = ""
        if coefficient == -1:
            sign = "-"
        elif coefficient != 1:
            # 3/2·x, not 3/2x (which reads as 3/(2x)).
            joint = "·" if text and coefficient.is_Rational and not coefficient.is_Integer else ""
            text = self._print(coefficient) + joint + text
        if denominator:
            below = self._juxtapose(sorted(denominator, key=self._key))
            text = (
                f"{text or '1'}/{below if len(denominator) == 1 and not denominator[0].is_Add else '(' + below + ')'}"
            )
        return sign + text

    @staticmethod
    def _key(factor):
        return _index_key(factor.base if factor.is_Pow else factor)

    def _juxtapose(self, factors) -> str:
        """Factors side by side; a middle dot between two configuration symbols (x_a·y_b,
        r11_a·x_a), whose names would otherwise run together."""

        def named(factor):
            base = factor.base if factor.is_Pow else factor
            return base.is_Symbol and "_" in base.name

        text = ""
        for index, factor in enumerate(factors):
            if index and named(factor) and named(factors[index - 1]):
                text += "·"
            text += self._factor(factor)
        return text

    def _print_Pow(self, expression):
        if expression.exp.is_Integer and expression.exp > 0:
            return self._atom(expression.base) + str(int(expression.exp)).translate(_SUPERSCRIPTS)
        return super()._print_Pow(expression)

    def _factor(self, factor):
        if factor.is_Pow and factor.exp.is_Integer and factor.exp > 0:
            return self._print_Pow(factor)
        return self._atom(factor)

    def _atom(self, factor):
        text = self._print(factor)
        return f"({text})" if factor.is_Add or (factor.is_Pow and not factor.exp.is_Integer) else text


class _Latex(LatexPrinter):
    """LaTeX with products in theory order (u¹ before u² before λ)."""

    def _print_Mul(self, expression):
        coefficient, factors = expression.as_coeff_mul()
        if any(not (f.is_Symbol or (f.is_Pow and f.base.is_Symbol)) for f in factors):
            return super()._print_Mul(expression)
        symbols = sorted(factors, key=lambda f: _index_key(f.base if f.is_Pow else f))
        body = " ".join(self._print(f) for f in symbols)
        if coefficient == 1:
            return body
        if coefficient == -1:
            return "- " + body
        return self._print(coefficient) + " " + body


def _latex(expression, names) -> str:
    return _Latex({"symbol_names": names}).doprint(expression)


def _plain(expression) -> str:
    if expression.is_Add:
        pieces = []
        for index, term in enumerate(expression.as_ordered_terms()):
            text = _Printer().doprint(term)
            if index == 0:
                pieces.append(text)
            elif text.startswith("-"):
                pieces.append(" - " + text[1:])
            else:
                pieces.append(" + " + text)
        text = "".join(pieces)
    else:
        text = _Printer().doprint(expression)
    return text.replace("**", "^").replace("*", "").replace("-", "−")


def _margin_form(expression):
    """A margin factored where it factors; expanded where factoring only pulls out a constant."""
    factored = sympy.factor(expression)
    _, rest = factored.as_coeff_Mul()
    return sympy.expand(expression) if rest.is_Add else factored


def render_text(problem: FormationProblem) -> str:
    """Every agent's equations, in the notation of theory §5 (Unicode)."""
    lines = []
    for index, agent in enumerate(problem.agents):
        equations = derive(problem, index)
        actuated = ", ".join(agent.group.basis_names[a] for a in agent.actuated)
        lines.append(
            f"agent {agent.name} ({agent.group.name}; actuated {actuated}; metric {agent.metric if isinstance(agent.metric, str) else list(agent.metric)})"
        )
        lines.append(f"  {equations.note}")
        for lhs, rhs, force in zip(equations.lhs, equations.rhs, equations.forces, strict=True):
            right = _plain(rhs) if rhs != 0 else ""
            if force != 0:
                right = f"{right} + {force}" if right else str(force)
            lines.append(f"  {_plain(lhs)} = {right or '0'}")
        for symbol, expression in equations.force_definitions.items():
            lines.append(f"  where {symbol} = {_plain(expression)}")
        for symbol, expression in equations.margin_definitions.items():
            lines.append(f"        {symbol} = {_plain(_margin_form(expression))}")
        for note in equations.symbol_notes:
            lines.append(f"  with {note}")
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def _latex_rows(equations: AgentEquations) -> list[tuple[str, str]]:
    """``(left, right)`` LaTeX of every equation and definition of one agent."""
    names = equations.latex_names
    rows = []
    for lhs, rhs, force in zip(equations.lhs, equations.rhs, equations.forces, strict=True):
        right = _latex(rhs, names) if rhs != 0 else ""
        if force != 0:
            right = f"{right} + {_latex(force, names)}" if right else _latex(force, names)
        rows.append((_latex(lhs, names), right or "0"))
    for symbol, expression in equations.force_definitions.items():
        rows.append((_latex(symbol, names), _latex(expression, names)))
    for symbol, expression in equations.margin_definitions.items():
        rows.append((_latex(symbol, names), _latex(_margin_form(expression), names)))
    return rows


def render_latex(problem: FormationProblem) -> str:
    """Every agent's equations as LaTeX, one ``\\begin{aligned}`` block per agent."""
    blocks = []
    for index in range(problem.size):
        equations = derive(problem, index)
        body = " \\\\\n".join(f"{left} &= {right}" for left, right in _latex_rows(equations))
        notes = "".join(f"\n% with {note}" for note in equations.symbol_notes)
        blocks.append(
            f"% agent {equations.name} ({equations.form} form){notes}\n\\begin{{aligned}}\n{body}\n\\end{{aligned}}"
        )
    return "\n\n".join(blocks) + "\n"


def latex_equations(problem: FormationProblem) -> list[str]:
    """Each equation alone as LaTeX (for rendering one at a time)."""
    return [f"{left} = {right}" for index in range(problem.size) for left, right in _latex_rows(derive(problem, index))]
