"""Claims about the lesson notebooks of ``lessons/``: they are paired, committed clean, and they run.

Each lesson is a pair: ``lessons/NN_name.py``, a jupytext percent-format source, and
``lessons/NN_name.ipynb``, the notebook, committed without outputs. The pair is checked to be a fixed
point of ``jupytext --sync``: the notebook is exactly what jupytext writes from the ``.py`` (keeping
the notebook's cell ids, as ``--sync`` does), and the ``.py`` is exactly what jupytext writes from
the notebook. An edit on either side followed by ``jupytext --sync`` therefore passes; an edit
without it fails with the command to run.

Each notebook is executed top to bottom with nbclient in fast mode (``CONTRACTIVE_MPC_FAST=1``,
which shortens every closed loop through ``contractive_mpc.settings.steps``) on the ``python3``
kernel. jupyter_client starts that kernel with the interpreter running the tests
(``sys.executable``), i.e. the ``.venv`` python when the suite runs through ``scripts/test.sh``;
``test_lesson_kernel_is_the_test_interpreter`` checks it. Every notebook ends with an ``assert``
on the claim it teaches, so a run that completes is a run whose claims held.

"Your turn" exercises follow one convention (lessons/README.md): a code cell tagged ``your-turn`` in
which the answer is ``...``, then a cell tagged ``check``, then a markdown cell tagged ``solution`` with
the answer in a ``python`` code block. The committed check prints ``not attempted yet``. During the
fast-mode run each check is also probed where it stands in the notebook: with a wrong answer
(:data:`WRONG_ANSWERS`) it must raise ``AssertionError``, with the solution it must print ``correct``;
then the unedited exercise cell runs again and the notebook continues. So every check is shown to
tell a right answer from a wrong one, and the notebook as committed still runs. Lessons with sliders
get :data:`WIDGET_PROBES` appended: it moves every control in the kernel, so each callback runs once
headless.

``lessons/homework/`` is not a lesson folder: its notebooks are built and checked elsewhere.
Run only the executions with ``bash scripts/test.sh -m notebook``; skip them with ``-m "not notebook"``.
"""

from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

import jupytext
import nbformat
import pytest
from jupytext.combine import combine_inputs_with_outputs
from nbclient import NotebookClient

REPO = Path(__file__).resolve().parents[1]
LESSONS_DIR = REPO / "lessons"
LESSONS = sorted(LESSONS_DIR.glob("*.ipynb"))  # top level only: not lessons/homework/
SOURCES = sorted(LESSONS_DIR.glob("[0-9][0-9]_*.py"))

KERNEL = "python3"
PAIRING = "ipynb,py:percent"
CELL_TIMEOUT = 300  # s per cell; in fast mode the slowest cell takes a few seconds

YOUR_TURN, CHECK, SOLUTION = "your-turn", "check", "solution"
NOT_ATTEMPTED, CORRECT = "not attempted yet", "correct"
#: A plausible wrong answer for each exercise, in notebook order: the check must reject it.
WRONG_ANSWERS: dict[str, list[str]] = {
    "01_pendulum_linearization": ["A_c_swing = A_c"],  # the Jacobian at the equilibrium theta* = 0.5, not at x1
    "02_terminal_weight": [  # the tail cost without epsilon I
        "tail_cost = sum(x @ (Q + K.T @ R @ K) @ x for x in"
        " (np.linalg.matrix_power(A_cl, j) @ x_start for j in range(300)))",
    ],
    "03_climb_forward_land": [  # roll and pitch swapped
        'rotor_signs = {"height": [1, 1, 1, 1], "roll": [1, -1, -1, 1], "pitch": [-1, -1, 1, 1],'
        ' "yaw": [1, -1, 1, -1]}',
    ],
    "04_spiral": [
        # the difference of the squares taken as 2 O d per pair instead of 4 O d
        "yaw_rotor_difference = (model.model.params.k * model.model.params.rho * model.model.params.A"
        " * scenario.values['spiral_angular_rate'][0] / (2 * model.model.hover_speed * model.model.params.eps))",
    ],
    "06_contractive_constraint": [  # the costs of the reference inputs instead of the warm start
        "zero_decision_costs = (cm.trajectory_cost(lin.x, u_ref, x_ref, u_ref, Q, R, tube.ctrl.P),"
        " tube.ctrl.worst_case_cost(lin.x, u_ref, x_ref, u_ref, width))",
    ],
    "07_outer_tube": ["w_1 = np.abs(lin.B_d[0]) @ rho_d[0]"],  # the remainder left out
    "08_inner_iterations": [  # the stopping pass not counted
        "passes_needed = int(np.argmax(np.array(results['(b) tilted, moving', 'plain'].iteration_steps)"
        " <= robust.tolerance))",
    ],
    "09_inside_one_solve": ['constraint_matrix_parameters = {"A", "B_u"}'],  # L_P forgotten
    "10_adding_a_constraint": ["pitch_rule = lambda p: cp.abs(p.dx[1:, 7]) <= 0.08"],  # on the deviation, not the pitch
}


#: Code run at the end of a lesson with widgets: it moves every control, as a student would, so each
#: callback runs once headless, and checks that the callbacks produced their runs (an error inside an
#: ``ipywidgets.Output`` is printed there, not raised, hence the count).
WIDGET_PROBES: dict[str, str] = {
    "05_comparison": """
before = len(explore_history)
moves = {"N": 4, "wind_bound": 0.5, "epsilon": 1.0, "warm_start": "hover"}
for name, value in moves.items():
    controls[name].value = value
assert len(explore_history) == before + len(moves), "a control's callback failed"
latest = explore_history[-1]
assert latest["settings"] == moves, latest["settings"]
assert latest["plain"].horizon == 4 and latest["plain"].n_steps > 0 and latest["iterated"].n_steps > 0
""",
    "07_outer_tube": """
before = len(explore_history)
moves = {"N": 5, "wind_bound": 0.5, "epsilon": 1.0, "warm_start": "hover"}
for name, value in moves.items():
    controls[name].value = value
assert len(explore_history) == before + len(moves), "a control's callback failed"
inside, plan_N = explore_history[-1]
assert plan_N.u.shape[0] == 5 and len(inside) == 100
assert tube_and_draws.cache_info().currsize >= len(moves) + 1   # every setting flown, the hover reading included
""",
}


def _execute(nb: nbformat.NotebookNode, monkeypatch) -> nbformat.NotebookNode:
    monkeypatch.setenv("CONTRACTIVE_MPC_FAST", "1")  # inherited by the kernel process
    client = NotebookClient(nb, kernel_name=KERNEL, timeout=CELL_TIMEOUT,
                            resources={"metadata": {"path": str(LESSONS_DIR)}})
    return client.execute()


def _tags(cell) -> list[str]:
    return cell.get("metadata", {}).get("tags", [])


def _exercises(nb: nbformat.NotebookNode) -> list[dict]:
    """The exercises of a lesson: indices of the your-turn and check cells, and the solution code."""
    found = []
    for i, cell in enumerate(nb.cells):
        if YOUR_TURN not in _tags(cell):
            continue
        assert cell.cell_type == "code" and "= ..." in cell.source, f"cell {i}: a your-turn cell assigns `...`"
        check, solution = nb.cells[i + 1], nb.cells[i + 2]
        assert check.cell_type == "code" and CHECK in _tags(check), f"cell {i + 1}: a check follows a your-turn cell"
        assert solution.cell_type == "markdown" and SOLUTION in _tags(solution), \
            f"cell {i + 2}: a solution (markdown, tagged solution) follows the check"
        code = re.findall(r"```python\n(.*?)```", solution.source, flags=re.DOTALL)
        assert len(code) == 1, f"cell {i + 2}: the solution holds one python code block"
        found.append({"your_turn": i, "check": i + 1, "solution": code[0]})
    return found


def _text(cell) -> str:
    return "".join(o.get("text", "") for o in cell.outputs if o.output_type == "stream")


def _with_probes(nb: nbformat.NotebookNode, wrong: list[str],
                 probe_widgets: str = "") -> tuple[nbformat.NotebookNode, list[dict]]:
    """The notebook with each check probed right after it (wrong answer, solution, then the exercise
    again) and the widget probe, if any, at the end."""
    exercises = _exercises(nb)
    assert len(wrong) == len(exercises), f"{len(exercises)} exercises, {len(wrong)} wrong answers in WRONG_ANSWERS"
    cells, probes = [], []
    by_check = {ex["check"]: (ex, bad) for ex, bad in zip(exercises, wrong, strict=True)}
    for i, cell in enumerate(nb.cells):
        cells.append(cell)
        if i not in by_check:
            continue
        ex, bad = by_check[i]
        check_src, exercise_src = cell.source, nb.cells[ex["your_turn"]].source
        probe = {"committed": len(cells) - 1}
        cells.append(nbformat.v4.new_code_cell(bad))
        cells.append(nbformat.v4.new_code_cell(check_src, metadata={"tags": ["raises-exception"]}))
        probe["wrong"] = len(cells) - 1
        cells.append(nbformat.v4.new_code_cell(ex["solution"]))
        cells.append(nbformat.v4.new_code_cell(check_src))
        probe["solution"] = len(cells) - 1
        cells.append(nbformat.v4.new_code_cell(exercise_src))  # back to the unedited exercise
        probes.append(probe)
    if probe_widgets:
        cells.append(nbformat.v4.new_code_cell(probe_widgets))
    probed = nbformat.from_dict({**nb, "cells": cells})
    return probed, probes


def test_there_are_lessons():
    names = [p.name for p in LESSONS]
    assert names, "no notebooks in lessons/"
    assert all(name[:2].isdigit() and name[2] == "_" for name in names), names  # NN_topic.ipynb, read in order
    assert [p.stem for p in SOURCES] == [p.stem for p in LESSONS], "every lesson is a .py / .ipynb pair"


@pytest.mark.parametrize("path", LESSONS, ids=[p.name for p in LESSONS])
def test_lesson_is_committed_without_outputs(path):
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    dirty = [i for i, cell in enumerate(nb.cells)
             if cell.cell_type == "code" and (cell.outputs or cell.execution_count is not None)]
    assert not dirty, (f"{path.name}: cells {dirty} have outputs or an execution count; clear them before committing "
                       f"(.venv/bin/jupyter nbconvert --clear-output --inplace lessons/{path.name})")
    assert nb.metadata.get("kernelspec", {}).get("name") == KERNEL


@pytest.mark.parametrize("path", LESSONS, ids=[p.name for p in LESSONS])
def test_lesson_is_paired_with_its_source(path, tmp_path):
    """The notebook and its percent-format source are what ``jupytext --sync`` makes of each other."""
    source = path.with_suffix(".py")
    hint = f"run `.venv/bin/jupytext --sync lessons/{source.name}` (or lessons/{path.name}, whichever you edited)"
    notebook = jupytext.read(path)
    assert notebook.metadata.get("jupytext", {}).get("formats") == PAIRING, f"{path.name}: not paired as {PAIRING}"

    # The notebook built from the source, with the committed notebook's cell ids and outputs (none).
    built = tmp_path / path.name
    jupytext.write(combine_inputs_with_outputs(jupytext.read(source), notebook, fmt="py:percent"), built)
    assert built.read_text(encoding="utf-8") == path.read_text(encoding="utf-8"), \
        f"{path.name} differs from what jupytext builds from {source.name}: {hint}"

    # And the source written from the notebook: the .py is in jupytext's own form, so syncing from
    # either side leaves both files unchanged.
    written = tmp_path / source.name
    jupytext.write(notebook, written, fmt="py:percent")
    assert written.read_text(encoding="utf-8") == source.read_text(encoding="utf-8"), \
        f"{source.name} differs from what jupytext writes from {path.name}: {hint}"


@pytest.mark.notebook
def test_lesson_kernel_is_the_test_interpreter(monkeypatch):
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell(
        "import os, sys\nfrom contractive_mpc import settings\nprint(sys.executable)\nprint(settings.fast_mode())")]
    out = _execute(nb, monkeypatch).cells[0].outputs
    lines = "".join(o.get("text", "") for o in out if o.output_type == "stream").split()
    assert lines == [sys.executable, "True"], out


@pytest.mark.parametrize("path", LESSONS, ids=[p.name for p in LESSONS])
def test_exercises_follow_the_convention(path):
    nb = nbformat.read(path, as_version=4)
    exercises = _exercises(nb)
    assert len(WRONG_ANSWERS.get(path.stem, [])) == len(exercises), "one wrong answer per exercise in WRONG_ANSWERS"
    for ex in exercises:
        check = nb.cells[ex["check"]].source
        assert all(f'"{message}' in check for message in (NOT_ATTEMPTED, CORRECT, "not quite")), \
            f"cell {ex['check']}: a check prints the three messages of the convention"


@pytest.mark.parametrize("path", LESSONS, ids=[p.name for p in LESSONS])
def test_lesson_ends_with_its_claim_and_probes_its_widgets(path):
    code = [cell.source for cell in nbformat.read(path, as_version=4).cells if cell.cell_type == "code"]
    last = ast.parse(code[-1])
    assert any(isinstance(node, ast.Assert) for node in ast.walk(last)), f"{path.name}: the last code cell asserts"
    uses_widgets = any("ipywidgets" in source for source in code)
    assert uses_widgets == (path.stem in WIDGET_PROBES), f"{path.name}: a lesson with widgets has a WIDGET_PROBES entry"


@pytest.mark.notebook
@pytest.mark.parametrize("path", LESSONS, ids=[p.name for p in LESSONS])
def test_lesson_runs_in_fast_mode(path, monkeypatch):
    """The lesson as committed runs; each of its checks rejects a wrong answer and accepts the solution;
    its widgets' callbacks run."""
    nb, probes = _with_probes(nbformat.read(path, as_version=4), WRONG_ANSWERS.get(path.stem, []),
                              WIDGET_PROBES.get(path.stem, ""))
    done = _execute(nb, monkeypatch)
    for probe in probes:
        committed, wrong, solved = (done.cells[probe[key]] for key in ("committed", "wrong", "solution"))
        assert _text(committed).startswith(NOT_ATTEMPTED), _text(committed)
        errors = [o for o in wrong.outputs if o.output_type == "error"]
        assert errors and errors[0].ename == "AssertionError", f"the check accepted a wrong answer: {wrong.outputs}"
        assert _text(solved).startswith(CORRECT), f"the check rejected the solution: {solved.outputs}"
