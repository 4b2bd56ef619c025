"""Claims about ``scripts/lab.sh`` and ``contractive_mpc.lab``: the lessons open in JupyterLab unmodified.

JupyterLab marks a notebook modified when the running kernel's ``language_info`` differs from the one
the notebook was loaded with (checked in headless Chromium against JupyterLab 4: a lesson committed
with ``{name: python}`` shows the modified dot at once; one whose ``language_info`` equals the kernel's,
Python version included, does not). The contents manager that ``scripts/lab.sh`` starts JupyterLab
with must therefore hand out exactly what the ``python3`` kernel reports; this is checked against a
real kernel's ``kernel_info`` reply, through jupytext's pairing as JupyterLab loads it.
"""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import pytest
from jupyter_client.manager import start_new_kernel

from contractive_mpc import lab

REPO = Path(__file__).resolve().parents[1]
LESSONS = sorted((REPO / "lessons").glob("[0-9][0-9]_*.ipynb"))


@pytest.fixture(scope="module")
def kernel_reply() -> dict:
    km, kc = start_new_kernel(kernel_name=lab.KERNEL_NAME)
    try:
        return kc.kernel_info(reply=True, timeout=60)["content"]["language_info"]
    finally:
        kc.stop_channels()
        km.shutdown_kernel(now=True)


@pytest.fixture(scope="module")
def manager():
    """The manager as JupyterLab runs it: jupytext's pairing wrapped around ``LessonContentsManager``."""
    from jupytext import build_async_jupytext_contents_manager_class

    return build_async_jupytext_contents_manager_class(lab.LessonContentsManager)(root_dir=str(REPO))


def test_committed_lessons_store_only_the_language_name():
    """The premise: what is committed (the language's name, or nothing) differs from any kernel's full
    ``language_info``, so without the manager every lesson would open modified."""
    for path in LESSONS:
        metadata = json.loads(path.read_text(encoding="utf-8"))["metadata"]
        assert metadata["kernelspec"]["name"] == lab.KERNEL_NAME, path.name
        assert metadata.get("language_info", {"name": "python"}) == {"name": "python"}, path.name


def test_kernel_language_info_is_the_kernel_reply(kernel_reply):
    assert lab.kernel_language_info() == kernel_reply


@pytest.mark.parametrize("path", LESSONS, ids=lambda p: p.stem)
def test_a_lesson_loads_with_the_kernels_language_info(manager, kernel_reply, path):
    model = asyncio.run(manager.get(f"lessons/{path.name}", content=True, type="notebook"))
    metadata = model["content"]["metadata"]
    assert metadata["language_info"] == kernel_reply
    committed = json.loads(path.read_text(encoding="utf-8"))
    assert len(model["content"]["cells"]) == len(committed["cells"])  # the notebook itself, paired or not
    assert {k: v for k, v in metadata.items() if k != "language_info"} == \
        {k: v for k, v in committed["metadata"].items() if k != "language_info"}


def test_lab_script_uses_the_manager_and_allows_root():
    script = (REPO / "scripts" / "lab.sh").read_text(encoding="utf-8")
    assert "--ServerApp.contents_manager_class=contractive_mpc.lab.LessonContentsManager" in script
    assert '[ "$(id -u)" -eq 0 ] && args=(--allow-root' in script
