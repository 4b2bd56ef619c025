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

``lessons/homework/`` is not a lesson folder: its notebooks are built and checked elsewhere.
Run only the executions with ``bash scripts/test.sh -m notebook``; skip them with ``-m "not notebook"``.
"""

from __future__ import annotations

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


def _client(nb: nbformat.NotebookNode, monkeypatch) -> NotebookClient:
    monkeypatch.setenv("CONTRACTIVE_MPC_FAST", "1")  # inherited by the kernel process
    return NotebookClient(nb, kernel_name=KERNEL, timeout=CELL_TIMEOUT,
                          resources={"metadata": {"path": str(LESSONS_DIR)}})


def _execute(nb: nbformat.NotebookNode, monkeypatch) -> nbformat.NotebookNode:
    return _client(nb, monkeypatch).execute()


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


@pytest.mark.notebook
@pytest.mark.parametrize("path", LESSONS, ids=[p.name for p in LESSONS])
def test_lesson_runs_in_fast_mode(path, monkeypatch):
    _execute(nbformat.read(path, as_version=4), monkeypatch)
