"""A controller's problem printed as the paper writes it.

``ctrl.describe()`` gives plain text and a notebook displays the controller as Markdown with
LaTeX (``_repr_markdown_``): each constraint group with its equation number, written in the
paper's symbols, and what every Parameter of the code stands for. The cvxpy objects
themselves (``print(ctrl.constraints["(15)"][0])``) show the same constraint as cvxpy sees it,
with the weight factors inline.

Each problem class lists its own groups in its ``equations()`` hook (the plain groups here, (15)
in :mod:`.contractive`, (21) in :mod:`.tube`), next to the code that builds them; groups added
with ``add_constraint`` are printed as cvxpy prints them. The symbol list names only the symbols
the printed equations use.
"""

from __future__ import annotations

import re

#: What the Parameters and Variables of the problems stand for, in the paper's symbols:
#: ``(code names, LaTeX, meaning, marks)``; a row is listed when its code names or its marks
#: (how the plain text of the equations writes the symbol) occur in the printed equations.
SYMBOLS = (
    ("dx, du", r"\tilde x_{k+i|k},\ \tilde u_{k+i|k}",
     "deviations from the linearization trajectory (x^r, u^r), eq. (10): the decision", ()),
    ("x_lin, u_lin", r"x^r_{k+i|k},\ u^r_{k+i|k}",
     "linearization trajectory: the nonlinear prediction under the warm start u^0 (16)", ("x^r", "u^r")),
    ("x_ref, u_ref", r"x^{ref}_{k+i},\ u^{ref}_{k+i}", "the maneuver's reference (u_ref: the equilibrium input)", ()),
    ("A, B_u", r"A_{k+i|k},\ B_{u,k+i|k}", "Jacobians (11) of the discrete map along (x^r, u^r)", ("A_i", "B_u,i")),
    ("c", r"c_i = F(x^r_i, u^r_i, d_i) - x^r_{i+1}", "residual of the trajectory (zero along a rollout)", ("c_i",)),
    ("e_x, e_u", r"x^r_i - x^{ref}_i,\ u^r_i - u^{ref}_i", "offsets of the linearization trajectory", ()),
    ("L_Q, L_R, L_P", r"L^T L = Q,\ R,\ P_{k|k}", "factors of the weights of (12)", ()),
    ("L_P_e_N", r"L_P (x^r_N - x^{ref}_N)", "one Parameter, so the problem stays DPP", ()),
    ("sqrt_J0", r"\sqrt{\mathcal J_0(k)}", "root of the bound of (15)", ("sqrt(J0)",)),
    ("tube_weight", r"\|L_Q w_i\|,\ \|L_P w_N\|", "weights of the outer tube's half-widths w_i (20)", ("w_i",)),
    ("sqrt_J0_delta", r"\sqrt{\mathcal J^\Delta_0(k)}", "root of the bound of (21)", ("sqrt(J0^Delta)",)),
)


def _mentions(text: str, token: str) -> bool:
    """Whether ``token`` occurs in ``text`` as a symbol (not inside a longer name)."""
    return re.search(rf"(?<![A-Za-z0-9]){re.escape(token)}(?![A-Za-z0-9])", text) is not None


def used_symbols(ctrl) -> list[tuple[str, str, str]]:
    """``(code, LaTeX, meaning)`` of the :data:`SYMBOLS` the controller's printed equations use.

    Parameters
    ----------
    ctrl : ConvexController
        The controller (its ``horizon`` and :meth:`~ConvexController.equations`).

    Returns
    -------
    list of tuple of str
    """
    text = " ".join(entry[2] for entry in _entries(ctrl))
    out = []
    for code, latex, meaning, marks in SYMBOLS:
        tokens = [name.strip() for name in code.split(",")] + list(marks)
        if any(_mentions(text, token) for token in tokens):
            out.append((code, latex, meaning))
    return out


def plain_groups(ctrl) -> list[tuple[str, str, str]]:
    """``(label, LaTeX, text)`` of the cost (12) and the groups of problem (14).

    Parameters
    ----------
    ctrl : PlainNMPC
        The controller (its horizon and weights).

    Returns
    -------
    list of tuple of str
    """
    N = ctrl.horizon
    return [
        ("(12) cost",
         r"\mathcal J(k) = \sum_{i=0}^{N-1} \big[\|x_i - x^{ref}_i\|_Q^2 + \|u_i - u^{ref}_i\|_R^2\big]"
         r" + \|x_N - x^{ref}_N\|_{P_{k|k}}^2,\quad x_i = x^r_i + \tilde x_i,\ u_i = u^r_i + \tilde u_i",
         f"J(k) = sum_{{i<N}} |x_i - x_ref_i|_Q^2 + |u_i - u_ref_i|_R^2 + |x_N - x_ref_N|_P^2, "
         f"x_i = x^r_i + dx_i, u_i = u^r_i + du_i (N = {N})"),
        ("(14) initial state", r"\tilde x_{k|k} = x_k - x^r_{k|k} = 0",
         "dx_0 = 0: the linearization trajectory starts at the measured state"),
        ("(14) LTV model (9)",
         r"\tilde x_{i+1} = A_i \tilde x_i + B_{u,i} \tilde u_i + c_i,\quad i = 0, \dots, N-1",
         f"dx_(i+1) = A_i dx_i + B_u,i du_i + c_i, i = 0..{N - 1} (eq. (9); c_i = 0 along a rollout)"),
        ("U", r"u_{min} - u^r_i \le \tilde u_i \le u_{max} - u^r_i",
         "u_i in U, a box on the inputs: u_min - u^r_i <= du_i <= u_max - u^r_i"),
    ]


def _user_groups(ctrl) -> list[tuple[str, str, str]]:
    out = []
    for label, (group, penalty) in ctrl.user_groups().items():
        # cvxpy prints p.x[1:, 6] as x_lin + dx[1:4, 6]: the indexing applies to the sum (x_lin + dx).
        text = ("; ".join(str(c) for c in group) + "  [x_lin + dx is p.x, u_lin + du is p.u]"
                + (" (softened: slack penalised in the objective)" if penalty is not None else ""))
        out.append((label, r"\texttt{" + label + "}", text))
    return out


def _entries(ctrl) -> list[tuple[str, str, str]]:
    return ctrl.equations() + _user_groups(ctrl)


def _header(ctrl) -> str:
    return (f"{type(ctrl).__name__}: N = {ctrl.horizon}, solver {ctrl.solver}"
            + (f", QP-first screening with {ctrl.qp_solver}" if ctrl.qp_solver else ""))


def as_text(ctrl) -> str:
    """Plain-text description of the controller's problem.

    Parameters
    ----------
    ctrl : ConvexController
        The controller (its ``horizon`` and :meth:`~ConvexController.equations`).

    Returns
    -------
    str
    """
    lines = [_header(ctrl), "  minimize J(k) over du subject to:"]
    for label, _, text in _entries(ctrl):
        lines.append(f"  [{label}] {text}")
    lines.append("  symbols:")
    lines += [f"    {code}: {meaning}" for code, _, meaning in used_symbols(ctrl)]
    return "\n".join(lines)


def as_markdown(ctrl) -> str:
    """Markdown with LaTeX for a notebook.

    Parameters
    ----------
    ctrl : ConvexController
        The controller (its ``horizon`` and :meth:`~ConvexController.equations`).

    Returns
    -------
    str
    """
    rows = [f"**{_header(ctrl)}**", "", r"$\min_{\tilde{\mathbf u}_k} \mathcal J(k)$ subject to", "",
            "| group | as in the paper |", "|---|---|"]
    for label, latex, text in _entries(ctrl):
        cell = f"${latex}$" if not latex.startswith(r"\texttt") else f"`{text}`"
        rows.append(f"| `{label}` | {cell} |")
    rows += ["", "| code | symbol | meaning |", "|---|---|---|"]
    rows += [f"| `{code}` | ${latex}$ | {meaning} |" for code, latex, meaning in used_symbols(ctrl)]
    return "\n".join(rows)
