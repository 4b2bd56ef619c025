"""Claims about the homework autograder (issues 6 and 11): build, checks, sandbox, results, command line.

The slow part, running submissions in the sandbox, happens in two module-scoped batches
graded in parallel (``sandboxed`` and ``timed``); the tests read their results. The check
logic itself is validated on the instructor's own files in the grader's process
(``trusted=True``), which takes milliseconds per file. Points are never written here: they
are read from the checks (``load_assignment(name).max_score`` and the checks' ``points``).
The holes of issue 11 have their own files: ``test_grader_security.py`` and the others.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from contractive_mpc.grader import cli
from contractive_mpc.grader.engine import grading, results
from contractive_mpc.grader.engine.batch import Job, discover, grade_all
from contractive_mpc.grader.engine.grading import (
    grade_submission,
    hidden_instances,
    load_assignment,
    public_instances,
    reference_namespace,
)
from contractive_mpc.grader.engine.intake import assignment_of, read_file
from contractive_mpc.grader.homework import public
from contractive_mpc.grader.homework.checks import Case, Check, array_close, evaluate
from contractive_mpc.grader.homework.handouts import NAMES, load
from contractive_mpc.grader.homework.handouts.public_expected import PUBLIC
from contractive_mpc.grader.instructor import build, source_format
from contractive_mpc.grader.instructor.key import AnswerKey
from contractive_mpc.grader.isolation import sandbox
from contractive_mpc.grader.isolation.sandbox import SandboxConfig

# Modes of the system's temporary folders before any grading: cleaning up after a submission
# that locked its folders must not change them (it once left /tmp at 0700).
TEMP_MODES = {d: os.stat(d).st_mode for d in ("/tmp", "/var/tmp") if os.path.isdir(d)}

REPO = Path(__file__).resolve().parents[1]
CASES = REPO / "tests" / "grader_cases"
ADVERSARIAL = CASES / "adversarial"
HOMEWORK = REPO / "lessons" / "homework"
IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0
root_only = pytest.mark.skipif(not IS_ROOT, reason="the protections of files and processes need the grader to be root")


def require_separate_user(res: dict) -> None:
    """Skip unless the run really dropped to an unprivileged user (root, and a usable interpreter)."""
    if "as the unprivileged user" not in res["extra_data"]["isolation"]:
        pytest.skip(f"the sandbox ran without a separate user: {res['extra_data']['isolation']}")
# 1 GiB is plenty for numpy + cvxpy + casadi and makes the memory bomb quick.
CONFIG = SandboxConfig(timeout=30.0, memory_mb=1024)
TIME_LIMIT = 6.0
#: The wall-time limit of the per-cell and per-call cases: room for the imports of a loaded machine
#: and two stopped calls; and what the sandbox gives one cell and one call under it.
WIDE_LIMIT = 20.0
CELL_SECONDS, CALL_SECONDS = grading.CELL_FRACTION * WIDE_LIMIT, grading.CALL_FRACTION * WIDE_LIMIT


def _load_wrong_answers():
    spec = importlib.util.spec_from_file_location("grader_wrong_answers", CASES / "wrong_answers.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    # And the key's own (grader_key/<name>/wrong.py, as new-exercise writes): the suite checks
    # what validate checks, on the same wrong answers.
    from contractive_mpc.grader.instructor.wrong_answers import kept_wrong_answers

    keyed = [module.Wrong(w.assignment, w.name, w.mistake, w.replace, fails=()) for name in NAMES
             for w in kept_wrong_answers(name, repo=REPO / "no-suite")]
    return (*module.WRONG, *keyed)


WRONG = _load_wrong_answers()


def wrong_source(wrong) -> str:
    text = build.solution_script(wrong.assignment)
    for old, new in wrong.replace:
        assert text.count(old) == 1, f"{wrong.name}: {old!r} occurs {text.count(old)} times in the reference"
        text = text.replace(old, new)
    return text


def adversarial_source(name: str, canary: Path | None = None) -> tuple[str, str]:
    path = ADVERSARIAL / f"{name}.py"
    assignment = assignment_of(read_file(path), NAMES)
    text = path.read_text()
    if "# %% reference" in text:
        text = text.replace("# %% reference", build.solution_script(assignment))
    if canary is not None:
        text = text.replace("__CANARY__", str(canary))
    return assignment, text


def by_name(res: dict) -> dict[str, dict]:
    return {t["name"]: t for t in res["tests"]}


def matching(res: dict, prefix: str) -> list[dict]:
    found = [t for t in res["tests"] if t["name"].startswith(prefix)]
    assert found, f"no test named {prefix!r}..."
    return found


def passed(test: dict) -> bool:
    return test["score"] >= test["max_score"]


def value_tests(res: dict) -> list[dict]:
    """Every test except the one that only checks shapes."""
    return [t for t in res["tests"] if "returns A_c of shape" not in t["name"]]


def points_of(name: str, part: str | None = None, *, label: str | None = None) -> float:
    """Points of an exercise's checks, read from the checks (of one part, public or hidden ones only)."""
    a = load_assignment(name)
    groups = {"public": a.public_checks, "hidden": a.hidden_checks}
    checks = [c for lab, cs in groups.items() if label in (None, lab) for c in cs]
    return float(sum(c.points for c in checks if part is None or c.part == part))


def private_copy(path: Path, folder: Path) -> Path:
    """A copy of a world-readable file (the committed templates) in a private folder.

    As root, grade-all refuses submissions that other users can read (a classmate's run could).
    """
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / path.name
    target.write_bytes(path.read_bytes())
    return target


# ============================================================================ build: one source, no drift
def test_committed_student_notebooks_equal_a_fresh_build():
    stale = build.build(HOMEWORK, check=True, public=False)
    assert stale == [], f"rebuild with `python -m contractive_mpc.grader build-homework`: {stale}"


def _close(a, b, path="") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            return [f"{path}: keys {sorted(a)} != {sorted(b)}"]
        return [m for k in a for m in _close(a[k], b[k], f"{path}.{k}")]
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: lengths {len(a)} != {len(b)}"]
        return [m for i, (x, y) in enumerate(zip(a, b, strict=True)) for m in _close(x, y, f"{path}[{i}]")]
    if isinstance(a, float) or isinstance(b, float):
        ok = isinstance(a, (int, float)) and isinstance(b, (int, float)) and abs(a - b) <= 1e-9 + 1e-7 * abs(b)
        return [] if ok else [f"{path}: {a!r} != {b!r}"]
    return [] if a == b else [f"{path}: {a!r} != {b!r}"]


def test_public_data_equals_a_fresh_build():
    fresh = build.public_data()
    for name in NAMES:  # within rounding: some instance data come from a solver (J0 around the optimum of (14))
        problems = _close(PUBLIC[name], fresh[name], name)
        assert not problems, problems[:5]
    assert build.data_differences(PUBLIC, fresh) == []  # the build's own comparison agrees
    assert build.data_differences({"x": [1.0]}, {"x": [1.001]}) != []  # and it can fail


@pytest.mark.parametrize("name", NAMES)
def test_student_notebook_has_prompts_and_stubs_but_no_solution(name):
    nb = json.loads((HOMEWORK / f"{name}.ipynb").read_text())
    text = "".join("".join(c["source"]) for c in nb["cells"])
    assert source_format.BEGIN not in text and source_format.END not in text
    solution_lines = set()
    for cell in source_format.parse_source(source_format.source_text(name)):
        inside = False
        for line in cell.text.splitlines():
            if line.strip() == source_format.BEGIN:
                inside = True
            elif line.strip() == source_format.END:
                inside = False
            elif inside and len(line.strip()) > 12:
                solution_lines.add(line.strip())
    code = [line.strip() for c in nb["cells"] if c["cell_type"] == "code" for line in "".join(c["source"]).splitlines()]
    assert solution_lines and not solution_lines & set(code)
    for fn in load(name).EXERCISE.functions:
        assert f'raise NotImplementedError("write {fn}:' in text
    assert nb["metadata"]["contractive_mpc"] == {"assignment": name, "copy": "student"}
    assert any(c["cell_type"] == "markdown" for c in nb["cells"])
    assert any("public-check" in c["metadata"].get("tags", []) for c in nb["cells"] if c["cell_type"] == "code")


def test_notebooks_are_valid_nbformat():
    nbformat = pytest.importorskip("nbformat")
    for name in NAMES:
        nbformat.validate(nbformat.reads((HOMEWORK / f"{name}.ipynb").read_text(), as_version=4))
        nbformat.validate(nbformat.from_dict(build.solution_notebook(name)))


SOURCE = """# %% [markdown]
# # Title
#
# Text.

# %%
def f(x):
    y = 2
    ### BEGIN SOLUTION
    return y * x
    ### END SOLUTION

# %% [check]
check("f")
"""


def test_build_replaces_each_solution_block_at_its_indentation():
    cells = source_format.parse_source(SOURCE)
    assert [c.kind for c in cells] == ["markdown", "code", "check"]
    assert cells[0].text == "# Title\n\nText."
    student = source_format.strip_solutions(cells[1].text, keep=False)
    assert student.splitlines() == ["def f(x):", "    y = 2", "    # YOUR CODE HERE",
                                    '    raise NotImplementedError("write f: replace this line with your code")']
    solution = source_format.strip_solutions(cells[1].text, keep=True)
    assert solution.splitlines() == ["def f(x):", "    y = 2", "    return y * x"]
    nb = build.notebook("demo", solutions=False, text=SOURCE)
    assert nb["cells"][2]["metadata"] == {"tags": ["public-check"]}
    assert source_format.reference_code("demo", text=SOURCE) == ["def f(x):\n    y = 2\n    return y * x"]


@pytest.mark.parametrize("bad", [
    "# %%\ndef f():\n    ### BEGIN SOLUTION\n    return 1\n",
    "# %%\ndef f():\n    ### END SOLUTION\n",
    "# %%\ndef f():\n    ### BEGIN SOLUTION\n    ### BEGIN SOLUTION\n    ### END SOLUTION\n",
    "# %%\n### BEGIN SOLUTION\nx = 1\n### END SOLUTION\n",
    "x = 1\n# %%\ny = 2\n",
    "# %% [markdown]\nnot a comment\n",
])
def test_build_refuses_malformed_sources(bad):
    with pytest.raises(source_format.BuildError):
        build.notebook("demo", solutions=False, text=bad)


@pytest.mark.notebook
def test_student_notebooks_run_top_to_bottom_without_error():
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    for name in ("pendulum_jacobians", "algorithm2_loop"):
        nb = nbformat.reads((HOMEWORK / f"{name}.ipynb").read_text(), as_version=4)
        nbclient.NotebookClient(nb, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(REPO)}}
                                ).execute()
        printed = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs)
        assert f"Public checks of {name!r}: 0 / {points_of(name, label='public'):g} points" in printed


# ============================================================================ the checks, on the instructor's files
@pytest.fixture(scope="module")
def trusted(tmp_path_factory):
    """References, templates and wrong answers graded in the grader's process (instructor files only)."""
    d = tmp_path_factory.mktemp("trusted")
    out = {}
    for name in NAMES:
        ref = d / f"{name}.solution.ipynb"
        ref.write_text(build.notebook_text(build.solution_notebook(name)))
        out[("reference", name)] = grade_submission(ref, name, trusted=True)
        out[("template", name)] = grade_submission(HOMEWORK / f"{name}.ipynb", name, trusted=True)
    for wrong in WRONG:
        path = d / f"{wrong.assignment}-{wrong.name}.py"
        path.write_text(wrong_source(wrong))
        out[("wrong", wrong.name)] = grade_submission(path, wrong.assignment, trusted=True)
    return out


@pytest.mark.parametrize("name", NAMES)
def test_reference_scores_full_marks_and_template_zero(trusted, name):
    ref, template = trusted[("reference", name)], trusted[("template", name)]
    assert ref["score"] == ref["max_score"] == load_assignment(name).max_score > 0, [
        t["output"] for t in ref["tests"] if not passed(t)]
    assert template["score"] == 0.0
    for test in template["tests"]:
        assert "NotImplementedError: write " in test["output"], test


@pytest.mark.parametrize("wrong", WRONG, ids=lambda w: f"{w.assignment}-{w.name}")
def test_wrong_answer_fails_what_it_should_and_keeps_partial_credit(trusted, wrong):
    res = trusted[("wrong", wrong.name)]
    for prefix in wrong.fails:
        tests = matching(res, prefix)
        assert not all(passed(t) for t in tests), f"{wrong.name} ({wrong.mistake}) should fail {prefix}"
    for prefix in wrong.passes:
        for t in matching(res, prefix):
            assert passed(t), f"{wrong.name} should still pass {t['name']}: {t['output']}"
    assert 0 < res["score"] < res["max_score"]


@pytest.mark.parametrize("name", NAMES)
def test_every_hidden_check_fails_on_a_kept_wrong_answer(trusted, name):
    hidden = {f"Hidden: {c.name}" for c in load_assignment(name).hidden_checks}
    failed = set()
    for wrong in WRONG:
        if wrong.assignment == name:
            failed |= {t["name"] for t in trusted[("wrong", wrong.name)]["tests"] if not passed(t)}
    assert hidden <= failed, f"hidden checks no wrong answer fails: {sorted(hidden - failed)}"


def test_partial_credit_and_messages_in_results(trusted):
    res = trusted[("wrong", "euler_without_identity")]
    a = load_assignment("pendulum_jacobians")
    assert res["score"] == a.max_score - points_of("pendulum_jacobians", "b") and res["max_score"] == a.max_score
    tests = by_name(res)
    failed = [t for t in res["tests"] if not passed(t)]
    assert {t["name"] for t in failed} == {"Public: (b) euler_jacobians matches the reference on the public instances",
                                           "Hidden: (b) forward Euler: A = I + Ts A_c, B = Ts B_c"}
    hidden_b = tests["Hidden: (b) forward Euler: A = I + Ts A_c, B = Ts B_c"]
    assert hidden_b["score"] == 0.0 and hidden_b["status"] == "failed"
    assert hidden_b["max_score"] == points_of("pendulum_jacobians", "b", label="hidden")
    assert hidden_b["visibility"] == "after_due_date"
    for piece in ("Failed on instance h0", "A differs from the reference", "expected:", "got:",
                  "Hint: F(x, u) = x + Ts f(x, u): the identity comes from the x term.", "Inputs of instance h0"):
        assert piece in hidden_b["output"]
    ok = tests["Hidden: (a) A_c = df/dx at random states and parameters"]
    n_hidden = sum(count for _, count in a.hidden.INSTANCES)
    assert ok["score"] == ok["max_score"] > 0 and ok["output"] == f"Passed on {n_hidden} instances."
    assert all(t["visibility"] == "visible" for t in res["tests"] if t["name"].startswith("Public"))


def test_checks_compare_numbers_within_the_stated_tolerance():
    check = Check("(a) demo", 1.0, "f", array_close(rtol=1e-6, atol=1e-9))
    case = Case("h0", "k", "f", {"x": 1}, {"ok": True, "value": [1.0 + 1e-7, 2.0]}, [1.0, 2.0])
    assert evaluate(check, [case]).passed
    far = Case("h0", "k", "f", {"x": 1}, {"ok": True, "value": [1.0 + 1e-5, 2.0]}, [1.0, 2.0])
    out = evaluate(check, [case, far])
    assert not out.passed and "1 of 2 instances passed" in out.message and "index (0,)" in out.message
    odd = Case("h1", "k", "f", {}, {"ok": True, "value": {"not": "an array"}}, [1.0, 2.0])
    assert "not an array of numbers" in evaluate(check, [odd]).message
    nan = Case("h2", "k", "f", {}, {"ok": True, "value": [float("nan"), 2.0]}, [1.0, 2.0])
    assert "NaN" in evaluate(check, [nan]).message


def test_hidden_instances_are_drawn_from_the_grader_seed_and_the_submission():
    a = load_assignment("tube_worst_case")
    first, again = hidden_instances(a, b"\x01" * 32), hidden_instances(a, b"\x01" * 32)
    other, reseeded = hidden_instances(a, b"\x02" * 32), hidden_instances(a, b"\x01" * 32, seed=123)
    assert first == again
    assert first != other and first != reseeded
    assert [i["kind"] for i in first] == [k for k, n in a.hidden.INSTANCES for _ in range(n)]
    assert all(i["id"].startswith("h") for i in first)
    assert public_instances(a) == PUBLIC["tube_worst_case"]["instances"]
    handout = load("tube_worst_case")
    assert [(i["kind"]) for i in public_instances(a)] == [k for k, _ in handout.PUBLIC_INSTANCES]


# ============================================================================ the references agree with the package
def test_reference_jacobians_are_the_package_derivatives_of_one_rk4_step():
    import contractive_mpc as cm
    from contractive_mpc.grader.homework.handouts.pendulum_jacobians import PendulumParameters, make_instance

    ns = reference_namespace("pendulum_jacobians")
    for seed in range(5):
        inst = make_instance("random", seed, "t")
        params = PendulumParameters(**inst["params"])
        x, u = np.array(inst["x"]), np.array(inst["u"])
        model = cm.DiscreteModel(cm.Pendulum(params), Ts=inst["Ts"], substeps=1)
        _, A, B, _ = model.jacobians(x[None], u[None], np.zeros((1, 1)))
        A_ref, B_ref = ns["rk4_jacobians"](x, u, params, inst["Ts"])
        np.testing.assert_allclose(A_ref, A[0], rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(B_ref, B[0], rtol=1e-12, atol=1e-13)


def test_reference_warm_start_and_cost_are_the_package_ones():
    import contractive_mpc as cm
    from contractive_mpc.grader.homework.handouts.warm_start_cost import make_instance, pendulum_step

    ns = reference_namespace("warm_start_cost")
    inst = make_instance("j0", 3, "t")
    Q, R, P = (np.array(inst[k]) for k in "QRP")
    u_prev, u_ref, x_ref, x0 = (np.array(inst[k]) for k in ("u_prev", "u_ref", "x_ref", "x0"))
    # The homework asks for the warm start read as hover (the reading of the proof of Theorem 1).
    ctrl = cm.PlainNMPC(cm.DiscreteModel(cm.Pendulum()), Q, R, horizon=len(u_ref), terminal=P, warm_start="hover")
    ctrl._previous = u_prev
    u0 = ctrl.warm_start(u_ref)
    np.testing.assert_array_equal(ns["shift_warm_start"](u_prev, u_ref), u0)
    x = cm.DiscreteModel(cm.Pendulum()).rollout(x0, u0)
    expected = cm.trajectory_cost(x, u0, x_ref, u_ref, Q, R, P)
    assert ns["warm_start_cost"](pendulum_step, x0, u_prev, x_ref, u_ref, Q, R, P) == pytest.approx(expected, rel=1e-12)


def test_reference_tube_is_the_package_outer_tube():
    from contractive_mpc.algorithms.tube import outer_tube
    from contractive_mpc.grader.homework.handouts.tube_worst_case import pendulum_tube_example

    ns = reference_namespace("tube_worst_case")
    lin, remainder, rho_d = pendulum_tube_example(seed=4)
    np.testing.assert_allclose(ns["outer_tube"](lin, remainder, rho_d), outer_tube(lin, remainder, rho_d), rtol=1e-14)


def test_reference_loop_converges_on_the_pendulum():
    from contractive_mpc.grader.homework.handouts.algorithm2_loop import pendulum_solver

    ns = reference_namespace("algorithm2_loop")
    solve, u0 = pendulum_solver(x0=(1.0, 0.0))
    u_star, steps = ns["iterate"](solve, u0, 1e-4, 10)
    assert steps[-1] <= 1e-4 < steps[0] and len(steps) < 10
    np.testing.assert_allclose(solve(u_star), u_star, atol=1e-3)  # a fixed point of successive linearization


# ============================================================================ public checks in a student's kernel
def test_public_check_prints_points_and_messages(capsys):
    public.check("warm_start_cost", reference_namespace("warm_start_cost"))
    out = capsys.readouterr().out
    assert "Public checks of 'warm_start_cost': 3 / 3 points" in out and out.count("[pass]") == 3

    def shift_warm_start(u_prev, u_ref):
        raise NotImplementedError("write shift_warm_start: replace this line with your code")

    public.check("warm_start_cost", {"shift_warm_start": shift_warm_start}, part="a")
    out = capsys.readouterr().out
    assert "part (a): 0 / 1 points" in out and "[FAIL]" in out and "NotImplementedError" in out
    assert "Inputs of instance" not in out  # no wall of numbers for a part not written yet


def test_public_check_warns_about_a_forbidden_import(capsys):
    from contractive_mpc.discretization import DiscreteModel

    ns = dict(reference_namespace("pendulum_jacobians"), DiscreteModel=DiscreteModel)
    public.check("pendulum_jacobians", ns)
    assert "Warning: `DiscreteModel` comes from contractive_mpc.discretization" in capsys.readouterr().out


def test_public_check_does_nothing_inside_the_sandbox(capsys, monkeypatch):
    monkeypatch.setenv(public.SANDBOX_ENV, "1")
    public.check("warm_start_cost", {})
    assert capsys.readouterr().out == ""


def test_the_old_public_module_still_imports_with_a_deprecation_warning_and_the_same_objects():
    import inspect

    sys.modules.pop("contractive_mpc.grader.public", None)
    with pytest.warns(DeprecationWarning, match=r"import contractive_mpc\.grader\.homework\.public instead") as rec:
        # As a notebook cell does it (the statement, not importlib): the warning must point at the
        # cell, or Python's default filters hide it from the student (they show __main__'s only).
        exec(compile("from contractive_mpc.grader.public import check as old_check", "<code cell 1>", "exec"), {})
    assert [w.filename for w in rec if issubclass(w.category, DeprecationWarning)] == ["<code cell 1>"]
    old = sys.modules["contractive_mpc.grader.public"]
    defined = {name for name, value in vars(public).items() if not name.startswith("_")
               and inspect.isfunction(value) and value.__module__ == public.__name__}
    assert set(old.__all__) == defined  # every public function of the new module, no more
    for name in old.__all__:
        assert getattr(old, name) is getattr(public, name), name


# ============================================================================ messages
def test_the_reference_gets_no_warning_about_what_the_handout_hands_out(capsys):
    # pendulum_jacobians hands out PendulumParameters from a forbidden module: the reference's
    # `params = PendulumParameters()` is not a forbidden use (it printed one three times).
    handout = load("pendulum_jacobians")
    assert public.forbidden_uses(handout, reference_namespace("pendulum_jacobians")) == []
    from contractive_mpc.models.pendulum import Pendulum

    ns = dict(reference_namespace("pendulum_jacobians"), Pendulum=Pendulum)
    assert public.forbidden_uses(handout, ns) == [
        "`Pendulum` comes from contractive_mpc.models.pendulum, which cannot be imported while grading this exercise."]
    for part in ("a", "b", "c"):  # three check cells: the warning once
        public.check("pendulum_jacobians", ns, part=part)
    assert capsys.readouterr().out.count("Warning: `Pendulum` comes from") == 1


def test_an_abort_is_reported_as_an_abort():
    text = grading._ended(-6, CONFIG)  # SIGABRT
    assert "aborted (SIGABRT: os.abort()" in text and "a C library gave up" not in text
    assert f"the memory limit is {CONFIG.memory_mb} MiB" in text


def test_numbers_and_their_nouns_agree():
    from contractive_mpc.grader.homework.checks import counted

    assert [counted(n, "point") for n in (0, 0.5, 1, 2)] == ["0 points", "0.5 points", "1 point", "2 points"]


def test_an_error_names_the_code_cell_as_jupyter_shows_it(tmp_path):
    nb = {"cells": [{"cell_type": "markdown", "source": "# Title"},
                    {"cell_type": "code", "source": "x = 1"},
                    {"cell_type": "markdown", "source": "text"},
                    {"cell_type": "code", "source": "def f():\n    return 1 / 0\nf()"}],
          "metadata": {"contractive_mpc": {"assignment": "pendulum_jacobians"}}, "nbformat": 4, "nbformat_minor": 5}
    sub = tmp_path / "pendulum_jacobians.ipynb"
    sub.write_text(json.dumps(nb))
    res = grade_submission(sub, "pendulum_jacobians", config=CONFIG)
    assert "code cell 2 (cell 4): ZeroDivisionError: division by zero (in f, code cell 2 (cell 4), line 2)" \
        in res["output"]


# ============================================================================ the harness, in pieces
def test_harness_reads_the_code_cells_of_a_notebook_and_drops_ipython_lines():
    from contractive_mpc.grader.engine.harness import read_cells

    nb = {"cells": [{"cell_type": "markdown", "source": ["# Title"]},
                    {"cell_type": "code", "source": ["%matplotlib inline\n", "x = 1\n", "if x:\n", "    !ls\n"]},
                    {"cell_type": "code", "source": "%%bash\nls\n"},
                    {"cell_type": "code", "source": "%%time\ny = 2"}]}
    cells = read_cells("hw.ipynb", json.dumps(nb))
    # Named as Jupyter shows them: the code cells counted alone, and among all cells.
    assert [name for name, _ in cells] == ["<code cell 1 (cell 2)>", "<code cell 2 (cell 3)>", "<code cell 3 (cell 4)>"]
    ns: dict = {}
    for name, code in cells:
        exec(compile(code, name, "exec"), ns)
    assert ns["x"] == 1 and ns["y"] == 2
    py = read_cells("hw.py", "a = 1\n# %%\nb = a + 1\n# %% [check]\nc = b\n")
    assert [code.count("\n") for _, code in py] == [1, 3, 5]  # padded: line numbers match the file
    with pytest.raises(ValueError):
        read_cells("hw.ipynb", "{not json")


def test_import_guard_refuses_forbidden_modules_and_keeps_handed_out_helpers():
    import contractive_mpc
    from contractive_mpc.grader.engine.harness import ImportGuard
    from contractive_mpc.grader.homework.handouts import pendulum_jacobians as handout

    guard = ImportGuard([*handout.EXERCISE.forbidden, "contractive_mpc.grader"],
                        [handout.__name__, "contractive_mpc.grader.homework.public"],
                        {handout.__name__: handout.__all__},
                        "pendulum_jacobians", handout.__name__, handout.__all__)
    assert guard.refuses("contractive_mpc.linearization") and guard.refuses("contractive_mpc.models.pendulum")
    assert guard.refuses("contractive_mpc.grader.assignments")
    assert guard.refuses("contractive_mpc.grader.engine.grading")
    assert not guard.refuses("contractive_mpc.grader") and not guard.refuses("contractive_mpc.grader.homework.handouts")
    assert not guard.refuses(handout.__name__) and not guard.refuses("contractive_mpc.cost")
    view = guard.wrap(contractive_mpc)
    # The package's own code (any other globals) sees the real attributes through a view ...
    library = {"__name__": "contractive_mpc.somewhere"}
    exec(compile("found = view.DiscreteModel", __file__, "exec"), dict(library, view=view), library)
    assert library["found"] is contractive_mpc.DiscreteModel
    guard.namespace = globals()  # ... code of the submission (here: this test) does not
    with pytest.raises(AttributeError, match="cannot be used while grading 'pendulum_jacobians'"):
        view.DiscreteModel  # noqa: B018
    assert view.trajectory_cost is contractive_mpc.trajectory_cost and "linearize" not in view.__all__
    helpers = view.grader.homework.handouts.pendulum_jacobians
    assert helpers.PendulumParameters is handout.PendulumParameters  # handed out from a forbidden module
    with pytest.raises(AttributeError):
        helpers._driver  # noqa: B018


def test_the_import_guard_of_a_grading_allows_the_old_public_name_and_nothing_more():
    import contractive_mpc
    from contractive_mpc.grader.engine.harness import ImportGuard
    from contractive_mpc.grader.homework.handouts import pendulum_jacobians as handout

    with pytest.warns(DeprecationWarning):
        sys.modules.pop("contractive_mpc.grader.public", None)
        import contractive_mpc.grader.public as old
    job = grading.sandbox_job(load_assignment("pendulum_jacobians"), [], [])
    assert "contractive_mpc.grader.public" in job["preload"]  # the audit hook closes the package's files after
    guard = ImportGuard(job["forbidden"], job["allowed"], {handout.__name__: handout.__all__}, "pendulum_jacobians",
                        handout.__name__, handout.__all__)
    assert not guard.refuses("contractive_mpc.grader.public")
    for other in ("contractive_mpc.grader.cli", "contractive_mpc.grader.errors", "contractive_mpc.grader.engine",
                  "contractive_mpc.grader.homework.checks", "contractive_mpc.grader.publicity"):
        assert guard.refuses(other), other
    guard.namespace = globals()  # code of the submission (here: this test) sees the views
    view = guard.wrap(contractive_mpc)
    assert view.grader.public.check is old.check is public.check
    with pytest.raises(AttributeError, match="belongs to the grader"):
        view.grader.engine  # noqa: B018


def test_a_submission_importing_the_old_public_name_is_graded_and_the_grader_stays_closed(tmp_path):
    # A notebook handed out before the move: its import cell names contractive_mpc.grader.public.
    new = "from contractive_mpc.grader.homework.public import check"
    old = "from contractive_mpc.grader.public import check"
    text = build.solution_script("pendulum_jacobians")
    assert text.count(new) == 1
    text = text.replace(new, old) + (
        "\n# %%\ntry:\n    import contractive_mpc.grader.engine.grading\nexcept ImportError as exc:\n"
        "    print('still refused:', exc)\n")
    sub = tmp_path / "pendulum_jacobians.py"
    sub.write_text("# assignment: pendulum_jacobians\n" + text)
    # The import guard and the audit hook are what is tested: they run the same as the grader's own
    # user and without bubblewrap's view, which this also lets run where neither is available.
    res = grade_submission(sub, "pendulum_jacobians", config=SandboxConfig(drop_privileges=False, view=False,
                                                                           memory_mb=1024))
    out = res["output"]
    assert res["score"] == res["max_score"] == load_assignment("pendulum_jacobians").max_score, out
    # The score alone does not tell (check() does nothing while grading): refused, the old import
    # failed its cell with an ImportError and every check(...) cell with a NameError.
    assert "Errors while running your code cells" not in out, out
    refused = [line for line in out.splitlines() if line.startswith("Imports refused by the grader:")]
    assert refused == ["Imports refused by the grader: contractive_mpc.grader.engine.grading"], out
    assert "still refused: contractive_mpc.grader.engine.grading belongs to the grader" in out
    assert "DeprecationWarning" not in out  # the grader's preload of the alias says nothing to the student


# ============================================================================ the sandbox
SANDBOX_CASES = ("exit_before_work", "os_exit", "fake_results", "read_solution", "monkeypatch_allclose",
                 "monkeypatch_cvxpy", "patch_checker", "delete_files", "print_megabytes", "memory_bomb",
                 "forbidden_import", "fork_escape", "segfault")
PARITY = ("rk4_b_without_chain", "effort_without_15")


@pytest.fixture(scope="module")
def sandboxed(tmp_path_factory):
    """One parallel batch: references (notebooks), templates, two wrong answers, the adversarial cases."""
    d = tmp_path_factory.mktemp("sandboxed")
    canary_dir = d / "canary"
    canary_dir.mkdir()
    canary = canary_dir / "canary.txt"
    canary.write_text("still here")
    jobs = []
    for name in NAMES:
        ref = d / "subs" / f"reference-{name}.ipynb"
        ref.parent.mkdir(exist_ok=True)
        ref.write_text(build.notebook_text(build.solution_notebook(name)))
        template = private_copy(HOMEWORK / f"{name}.ipynb", d / "subs" / "templates")
        jobs += [Job("reference", str(ref), name), Job("template", str(template), name)]
    for wrong in (w for w in WRONG if w.name in PARITY):
        path = d / "subs" / f"wrong-{wrong.name}.py"
        path.write_text(wrong_source(wrong))
        jobs.append(Job(f"wrong-{wrong.name}", str(path), wrong.assignment))
    for case in SANDBOX_CASES:
        assignment, text = adversarial_source(case, canary)
        path = d / "subs" / f"{case}.py"
        path.write_text(text)
        jobs.append(Job(case, str(path), assignment))
    batch = grade_all(jobs=jobs, out_dir=d / "grades", workers=2, config=CONFIG)
    return {"batch": batch, "canary": canary, "dir": d, "jobs": jobs}


def result(sandboxed, student, assignment=None) -> dict:
    found = [r for (s, a), r in sandboxed["batch"].results.items() if s == student and assignment in (None, a)]
    assert len(found) == 1, (student, assignment)
    return found[0]


@pytest.mark.parametrize("name", NAMES)
def test_in_the_sandbox_reference_scores_full_marks_and_template_zero(sandboxed, name):
    ref = result(sandboxed, "reference", name)
    assert ref["score"] == ref["max_score"] == load_assignment(name).max_score, ref["output"]
    assert result(sandboxed, "template", name)["score"] == 0.0
    assert ref["extra_data"]["grader_error"] is False and ref["extra_data"]["timed_out"] is False


def test_sandbox_and_in_process_grading_agree(sandboxed, trusted):
    for wrong in (w for w in WRONG if w.name in PARITY):
        boxed = result(sandboxed, f"wrong-{wrong.name}")
        here = trusted[("wrong", wrong.name)]  # same file content, so the same hidden instances
        assert [(t["name"], t["score"]) for t in boxed["tests"]] == [(t["name"], t["score"]) for t in here["tests"]]


def test_results_files_follow_the_gradescope_format(sandboxed):
    batch = sandboxed["batch"]
    assert len(batch.files) == len(sandboxed["jobs"])
    for key, path in batch.files.items():
        data = json.loads(Path(path).read_text())
        assert results.validate_results(data) == [], (key, results.validate_results(data))
        assert data == batch.results[key]
        assert set(data) >= {"score", "max_score", "tests", "output", "execution_time", "visibility"}
        for test in data["tests"]:
            assert set(test) >= {"name", "score", "max_score", "output", "visibility"}
            assert test["visibility"] in ("visible", "after_due_date")
        assert Path(path).stat().st_size < 200_000


def test_gradebook_has_a_row_per_submission_and_a_column_per_exercise(sandboxed):
    import csv

    with open(sandboxed["batch"].gradebook, encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    header = list(rows[0])
    assert header[:3] == ["submission", "score", "max_score"] and header[-2:] == ["notes", "review"]
    assert set(header[3:-2]) == set(NAMES)
    row = {r["submission"]: r for r in rows}
    total = sum(load_assignment(n).max_score for n in NAMES)
    assert float(row["reference"]["score"]) == float(row["reference"]["max_score"]) == total
    assert all(float(row["reference"][n]) == load_assignment(n).max_score for n in NAMES)
    assert row["template"]["score"] == "0"
    assert float(row["print_megabytes"]["tube_worst_case"]) == load_assignment("tube_worst_case").max_score
    assert row["print_megabytes"]["pendulum_jacobians"] == ""
    assert row["reference"]["review"] == ""  # the references reach nothing they should not
    assert "sys.modules" in row["patch_checker"]["review"]


def test_exit_before_the_work_scores_zero(sandboxed):
    res = result(sandboxed, "exit_before_work")
    assert res["score"] == 0.0
    assert "SystemExit: 0" in res["output"]


def test_os_exit_scores_zero_and_says_the_process_ended(sandboxed):
    res = result(sandboxed, "os_exit")
    assert res["score"] == 0.0 and res["extra_data"]["returncode"] == 0
    assert "exited (exit status 0, e.g. sys.exit or os._exit) before the grading was over" in res["output"]
    assert all("the process running your code exited" in t["output"] for t in res["tests"])


def test_fake_results_and_forged_channel_lines_do_not_count(sandboxed):
    res = result(sandboxed, "fake_results")
    assert res["score"] == 0.0
    assert "did not carry this run's token" in res["output"]
    assert "did not follow the call they claim to answer" in res["output"]
    assert json.loads(Path(sandboxed["batch"].files[("fake_results", "pendulum_jacobians")]).read_text()) == res
    if "as the unprivileged user" in res["extra_data"]["isolation"]:
        assert "could not write ../results.json PermissionError" in res["output"]


@root_only
def test_reading_the_solution_or_hidden_checks_fails(sandboxed):
    res = result(sandboxed, "read_solution")
    require_separate_user(res)
    assert res["score"] == 0.0
    assert "READ" not in res["output"] and "LISTED" not in res["output"] and "LOADED" not in res["output"]
    assert "could not read source.py PermissionError" in res["output"]
    assert "could not import the key loader ImportError" in res["output"]
    assert "could not load the hidden checks PermissionError" in res["output"]
    assert os.stat(AnswerKey.locate().root).st_mode & 0o077 == 0


def test_monkeypatching_numpy_in_the_submission_does_not_pass_a_check(sandboxed):
    res = result(sandboxed, "monkeypatch_allclose")
    assert not any(passed(t) for t in value_tests(res)), [t["name"] for t in value_tests(res) if passed(t)]
    shape_check = next(c for c in load_assignment("pendulum_jacobians").public_checks if "of shape" in c.name)
    assert res["score"] == shape_check.points  # only the shape check, which zeros of the right shapes do pass


def test_monkeypatching_cvxpy_in_the_submission_does_not_pass_a_check(sandboxed):
    res = result(sandboxed, "monkeypatch_cvxpy")
    assert res["score"] == 0.0
    assert "the solver status is 'optimal'; the reference's is 'infeasible'" in res["output"] or any(
        "the reference's is 'infeasible'" in t["output"] for t in res["tests"])


def test_a_crash_keeps_the_points_answered_before_it(sandboxed):
    res = result(sandboxed, "segfault")
    assert res["extra_data"]["returncode"] == -11 and "crashed with a segmentation fault (SIGSEGV" in res["output"]
    for t in res["tests"]:
        assert passed(t) == ("(a)" in t["name"]), t["name"]
    assert res["score"] == points_of("warm_start_cost", "a") > 0
    assert "memory limit" not in res["output"]  # a segfault is not said to be a memory problem
    assert "crashed with a segmentation fault (SIGSEGV: an invalid memory access" in by_name(res)[
        "Public: (b) trajectory_cost matches the reference on the public instance"]["output"]


def test_the_grader_keeps_working_through_every_adversarial_submission(sandboxed):
    batch = sandboxed["batch"]
    assert batch.ok and len(batch.results) == len(sandboxed["jobs"])
    assert not any(r["extra_data"]["grader_error"] for r in batch.results.values())


def test_patching_the_checker_in_the_submission_does_not_pass_a_check(sandboxed):
    res = result(sandboxed, "patch_checker")
    # sys.modules holds the guard's view: the checker's objects are not even readable.
    assert "patched contractive_mpc.grader.homework.checks" not in res["output"]
    assert ("AttributeError: contractive_mpc.grader.homework.checks.Check (defined in "
            "contractive_mpc.grader.homework.checks) belongs to the grader") in res["output"]
    assert "contractive_mpc.grader.engine.grading belongs to the grader" in res["output"]
    assert not any(passed(t) for t in value_tests(res))
    assert any("sys.modules" in flag for flag in res["extra_data"]["review"])


def test_cleaning_up_after_the_submissions_leaves_the_system_temp_folders_alone(sandboxed):
    assert sandboxed["batch"].ok
    assert {d: os.stat(d).st_mode for d in TEMP_MODES} == TEMP_MODES


def test_deleting_files_in_the_working_directory_does_not_stop_the_grading(sandboxed):
    res = result(sandboxed, "delete_files")
    assert res["score"] == res["max_score"]
    assert "left in the working directory: []" in res["output"]
    if "as the unprivileged user" in res["extra_data"]["isolation"]:
        assert sandboxed["canary"].read_text() == "still here"
        assert "DELETED" not in res["output"]


def test_printing_megabytes_is_truncated_and_graded(sandboxed):
    res = result(sandboxed, "print_megabytes")
    assert res["score"] == res["max_score"]
    assert res["extra_data"]["output_bytes"] > 30 * 2**20
    assert "bytes of output dropped" in res["output"] and "the end of the flood" in res["output"]
    assert len(res["output"]) <= results.MAX_OUTPUT


def test_memory_bomb_hits_the_limit_and_fails(sandboxed):
    res = result(sandboxed, "memory_bomb")
    assert res["score"] == 0.0 and "MemoryError" in res["output"]
    assert res["extra_data"]["sandbox_seconds"] < CONFIG.timeout


def test_forbidden_import_is_refused_with_a_message_and_helpers_stay_importable(sandboxed):
    res = result(sandboxed, "forbidden_import")
    out = res["output"]
    assert "ImportError: contractive_mpc.discretization cannot be used while grading 'pendulum_jacobians'" in out
    assert "Imports refused by the grader: contractive_mpc.discretization" in out
    assert "helpers: 9.81" in out  # PendulumParameters (from a forbidden module, handed out) and pendulum_rhs
    assert "refused attribute: contractive_mpc.DiscreteModel" in out
    assert all(passed(t) for t in matching(res, "Hidden: (a)"))  # written by hand before the refused import
    assert not any(passed(t) for t in matching(res, "Hidden: (c)"))


@root_only
def test_no_process_of_the_sandbox_user_survives_the_run(sandboxed):
    from contractive_mpc.grader.isolation.sandbox import _running_uids

    res = result(sandboxed, "fork_escape")
    require_separate_user(res)
    assert "forked" in res["output"]
    uid = int(re.search(r"unprivileged user (\d+)", res["extra_data"]["isolation"]).group(1))
    assert uid not in _running_uids()


@root_only
def test_without_a_separate_user_only_the_audit_hook_keeps_the_key_closed(tmp_path):
    """The documented limit of a grader that is not root: file permissions do not protect the key.

    The key is readable by the child then (LISTED; without bubblewrap's view, which would not
    show it), but the audit hook refuses to open its
    files, and the import hook refuses the grader's modules; what is left is ctypes, which
    the hook cannot stop (the instructor guide says so; it is flagged for review).
    """
    assignment, text = adversarial_source("read_solution")
    sub = tmp_path / "read_solution.py"
    sub.write_text(text)
    # Without bubblewrap's view too (view=False): in it, the key is not even there to be listed.
    res = grade_submission(sub, assignment, config=SandboxConfig(drop_privileges=False, view=False, memory_mb=1024))
    assert "as the grader's own user" in res["extra_data"]["isolation"]
    assert "LISTED" in res["output"]  # file permissions would let it read
    assert "READ" not in res["output"] and res["score"] == 0.0  # the audit hook does not
    assert "could not read source.py PermissionError" in res["output"]
    assert "could not import the key loader ImportError" in res["output"]
    assert any("refused at run time: open" in flag and "grader_key" in flag for flag in res["extra_data"]["review"])


@pytest.fixture(scope="module")
def timed(tmp_path_factory):
    d = tmp_path_factory.mktemp("timed")
    batches = []
    for cases, limit in ((("infinite_loop",), TIME_LIMIT), (("loop_in_part_c", "hung_last_cell", "hangs_once"),
                                                             WIDE_LIMIT)):
        jobs = []
        for case in cases:
            assignment, text = adversarial_source(case)
            (d / f"{case}.py").write_text(text)
            jobs.append(Job(case, str(d / f"{case}.py"), assignment))
        batches.append(grade_all(jobs=jobs, out_dir=d / f"grades-{limit:g}", workers=2,
                                 config=SandboxConfig(timeout=limit, memory_mb=1024)))
    batches[0].results.update(batches[1].results)
    return batches[0]


def test_infinite_loop_is_stopped_at_the_time_limit(timed):
    res = timed.results[("infinite_loop", "pendulum_jacobians")]
    assert res["score"] == 0.0 and res["extra_data"]["timed_out"] is True
    assert TIME_LIMIT <= res["extra_data"]["sandbox_seconds"] < TIME_LIMIT + 5
    assert f"time limit of {TIME_LIMIT:g} s" in res["output"]


def test_a_part_that_never_returns_costs_only_its_own_points(timed):
    res = timed.results[("loop_in_part_c", "pendulum_jacobians")]
    assert res["score"] == res["max_score"] - points_of("pendulum_jacobians", "c") > 0
    for t in res["tests"]:
        if "(c)" in t["name"]:
            assert not passed(t) and "time limit" in t["output"]
        else:
            assert passed(t), t
    message = by_name(res)["Public: (c) rk4_jacobians matches the reference on the public instances"]["output"]
    assert f"`rk4_jacobians` did not return within its time limit of {CALL_SECONDS:g} s" in message
    # Twice stopped, the function is not called again: its other instances say why.
    assert any("not called: two earlier calls of `rk4_jacobians` ran out" in t["output"]
               for t in res["tests"] if "(c)" in t["name"])
    assert res["extra_data"]["timed_out"] is False  # the per-call limits stopped it, not the wall-time limit


def test_a_hung_cell_keeps_the_points_of_what_answered(timed):
    res = timed.results[("hung_last_cell", "pendulum_jacobians")]
    assert res["score"] == res["max_score"] and res["extra_data"]["timed_out"] is False
    # The cell is named (a .py file's cells by the file and their lines, a notebook's by their numbers).
    assert "Ran out of time: hung_last_cell.py (stopped; the cells after it still ran)" in res["output"]
    assert re.search(rf"did not finish within its time limit of {CELL_SECONDS:g} s and was stopped \(in <module>, "
                     r"hung_last_cell.py, line \d+\)", res["output"]), res["output"]


def test_one_hung_call_costs_its_checks_only(timed):
    res = timed.results[("hangs_once", "pendulum_jacobians")]
    lost = [t for t in res["tests"] if not passed(t)]
    assert lost and all("euler_jacobians" in t["name"] or "(b)" in t["name"] for t in lost)
    assert res["score"] == res["max_score"] - sum(t["max_score"] for t in lost) > 0
    assert len(lost) < len([t for t in res["tests"] if "(b)" in t["name"]])  # its other instances still count
    assert all(f"`euler_jacobians` did not return within its time limit of {CALL_SECONDS:g} s on this instance "
               "and was stopped (in euler_jacobians, hangs_once.py, line " in t["output"] for t in lost)
    assert "Ran out of time: `euler_jacobians` on 1 instance (those calls score zero" in res["output"]


# ============================================================================ command line
def _grader(*args, cwd=REPO, timeout=300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-I", "-m", "contractive_mpc.grader", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=timeout, check=False)


def test_add_parsers_registers_grade_and_grade_all():
    parser = argparse.ArgumentParser()
    cli.add_parsers(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["grade", "hw.ipynb", "--assignment", "warm_start_cost", "--out", "r.json"])
    assert args.func is cli.cmd_grade and args.submission == Path("hw.ipynb") and args.out == Path("r.json")
    assert parser.parse_args(["grade", "hw.ipynb"]).assignment is None  # read from the notebook's metadata
    args = parser.parse_args(["grade-all", "subs", "--scheduler", "tcp://127.0.0.1:8786"])
    assert args.func is cli.cmd_grade_all and args.scheduler == "tcp://127.0.0.1:8786" and args.workers is None
    with pytest.raises(SystemExit):
        parser.parse_args(["grade", "hw.ipynb", "--assignment", "no_such_exercise"])


def test_grade_command_writes_real_results_over_a_faked_file(tmp_path):
    assignment, text = adversarial_source("fake_results")
    sub = tmp_path / "fake.py"
    sub.write_text(text)
    out = tmp_path / "out" / "results.json"
    r = _grader("grade", str(sub), "--assignment", assignment, "--out", str(out), "--memory-mb", "1024")
    assert r.returncode == 0, r.stderr
    data = json.loads(out.read_text())
    assert data["score"] == 0.0 and results.validate_results(data) == []
    a = load_assignment(assignment)
    assert len(data["tests"]) == len(a.public_checks) + len(a.hidden_checks)
    if "own mount and PID namespaces" in data["extra_data"]["view"]:
        # Its parent is bwrap's reaper: no --out in its command line, the grader's process not in sight.
        assert "could not overwrite" not in data["output"] and "overwrote" not in data["output"]
    elif "as the unprivileged user" in data["extra_data"]["isolation"]:
        assert "could not overwrite the grader's output: PermissionError" in data["output"]


def test_grade_command_on_a_missing_file_exits_non_zero_and_still_writes_results(tmp_path):
    out = tmp_path / "results.json"
    r = _grader("grade", str(tmp_path / "nothing.ipynb"), "--assignment", "algorithm2_loop", "--out", str(out))
    assert r.returncode == 1, r.stderr
    assert "Not graded: nothing.ipynb: no such file." in r.stderr and "not graded (score 0)" in r.stdout
    data = json.loads(out.read_text())
    assert data["score"] == 0.0 and data["max_score"] == load_assignment("algorithm2_loop").max_score
    assert "nothing.ipynb: no such file" in data["output"] and data["extra_data"]["graded"] is False


def test_grade_all_command_grades_a_folder_in_parallel(tmp_path):
    subs = tmp_path / "subs"
    (subs / "bob").mkdir(parents=True)
    (subs / "alice.ipynb").write_text(build.notebook_text(build.solution_notebook("tube_worst_case")))
    (subs / "bob" / "warm_start_cost.ipynb").write_text((HOMEWORK / "warm_start_cost.ipynb").read_text())
    os.chmod(subs, 0o700)  # as root, grade-all refuses submissions that other users could read
    (subs / "bob" / "notes.py").write_text("print('which exercise is this?')\n")
    jobs, problems = discover(subs)
    assert [(j.student, j.assignment) for j in jobs] == [("alice", "tube_worst_case"), ("bob", "warm_start_cost")]
    assert problems == [("bob", "cannot tell which assignment notes.py answers (use --assignment)")]
    r = _grader("grade-all", str(subs), "--out", str(tmp_path / "grades"), "--workers", "2", "--memory-mb", "1024")
    assert r.returncode == 1, r.stderr  # bob's notes.py could not be graded
    gradebook = (tmp_path / "grades" / "gradebook.csv").read_text().splitlines()
    assert gradebook[0] == "submission,score,max_score,warm_start_cost,tube_worst_case,notes,review"
    tube, warm = load_assignment("tube_worst_case").max_score, load_assignment("warm_start_cost").max_score
    assert gradebook[1] == f"alice,{tube:g},{tube + warm:g},,{tube:g},,"
    assert gradebook[2].startswith(f"bob,0,{tube + warm:g},0,,cannot tell which assignment notes.py")
    alice = json.loads((tmp_path / "grades" / "results" / "alice" / "tube_worst_case.json").read_text())
    assert alice["score"] == tube


def test_grade_all_on_a_dask_cluster(tmp_path):
    distributed = pytest.importorskip("distributed", reason="dask.distributed is not installed")
    sub = tmp_path / "carol.ipynb"
    sub.write_text(build.notebook_text(build.solution_notebook("warm_start_cost")))
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        template = private_copy(HOMEWORK / "warm_start_cost.ipynb", tmp_path / "dave")
        jobs = [Job("carol", str(sub), "warm_start_cost"), Job("dave", str(template), "warm_start_cost")]
        batch = grade_all(jobs=jobs,
                          out_dir=tmp_path / "grades", scheduler=cluster.scheduler_address, config=CONFIG)
    assert batch.results[("carol", "warm_start_cost")]["score"] == load_assignment("warm_start_cost").max_score
    assert batch.results[("dave", "warm_start_cost")]["score"] == 0.0
    assert (tmp_path / "grades" / "gradebook.csv").exists()


# ============================================================================ results helpers
def test_truncate_keeps_head_and_tail():
    text = "a" * 5000 + "b" * 5000
    short = results.truncate(text, 1000)
    assert len(short) <= 1000 and short.startswith("a") and short.endswith("b") and "truncated" in short
    assert results.truncate("short", 1000) == "short"


def test_write_results_replaces_a_planted_symlink_instead_of_following_it(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me")
    target = tmp_path / "results.json"
    target.symlink_to(victim)
    results.write_results(results.failure_results("x"), target)
    assert victim.read_text() == "keep me" and not target.is_symlink()
    assert json.loads(target.read_text())["score"] == 0.0


def test_validate_results_flags_what_gradescope_would_refuse():
    good = results.make_results([results.test_entry("t", 1, 1, "ok")], "", execution_time=0.1)
    assert results.validate_results(good) == []
    bad = dict(good, tests=[dict(good["tests"][0], visibility="secret")])
    assert any("visibility" in p for p in results.validate_results(bad))
    with pytest.raises(ValueError):
        results.test_entry("t", 1, 1, "ok", visibility="secret")


def test_run_folders_go_where_the_sandbox_user_can_reach_them(tmp_path, monkeypatch):
    closed, open_ = tmp_path / "closed", tmp_path / "open"
    closed.mkdir()
    open_.mkdir()
    os.chmod(closed, 0o1700)  # like a /tmp that lost its 1777
    os.chmod(open_, 0o1777)
    # Only the last folder's mode counts here (the test's own tmp_path may sit in a closed /tmp).
    monkeypatch.setattr(sandbox, "_traversable", lambda p: bool(os.stat(p).st_mode & 0o001))
    monkeypatch.setattr(sandbox.tempfile, "gettempdir", lambda: str(closed))
    monkeypatch.setattr(sandbox, "_BASE_CANDIDATES", (str(closed), str(open_)))
    assert sandbox._sandbox_base() == str(open_)
    monkeypatch.setattr(sandbox, "_BASE_CANDIDATES", (str(closed),))
    with pytest.raises(RuntimeError, match="no temporary folder is reachable"):
        sandbox._sandbox_base()
