"""Claims about the packaging: pinned environment, scripts, CI entry point and the README."""

from __future__ import annotations

import os
import re
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

import contractive_mpc

REPO = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())
README = (REPO / "README.md").read_text()


def _pins() -> dict[str, str]:
    pins = {}
    for line in (REPO / "environment.txt").read_text().splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        assert re.fullmatch(r"[A-Za-z0-9_.\-]+==[A-Za-z0-9_.+!\-]+", line), f"not an exact pin: {line!r}"
        name, version = line.split("==")
        pins[canonicalize_name(name)] = version
    return pins


def test_version_matches_package():
    assert PYPROJECT["project"]["version"] == contractive_mpc.__version__


def test_environment_pins_every_runtime_and_test_dependency():
    pins = _pins()
    assert canonicalize_name("contractive-mpc") not in pins
    wanted = PYPROJECT["project"]["dependencies"] + PYPROJECT["project"]["optional-dependencies"]["test"]
    for spec in wanted:
        req = Requirement(spec)
        name = canonicalize_name(req.name)
        assert name in pins, f"{req.name} is a dependency but not pinned in environment.txt"
        assert req.specifier.contains(pins[name]), f"environment.txt pins {name}=={pins[name]}, outside {spec}"


@pytest.mark.parametrize("path", [".ci/run", "scripts/test.sh", "scripts/figures.sh"])
def test_scripts_are_executable_bash(path):
    script = REPO / path
    assert os.access(script, os.X_OK), f"{path} is not executable"
    text = script.read_text()
    assert text.startswith("#!/usr/bin/env bash") and "set -euo pipefail" in text


def test_ci_runs_the_readme_test_command():
    assert "bash scripts/test.sh" in (REPO / ".ci/run").read_text()
    quick = README.split("## Quick start", 1)[1].split("##", 1)[0]
    block = re.search(r"```bash\n(.*?)```", quick, re.S).group(1)
    commands = [line.split("#")[0].strip() for line in block.splitlines() if line.split("#")[0].strip()]
    assert commands == ["bash scripts/figures.sh", "bash scripts/test.sh"]


def test_readme_example_runs():
    """The "API at a glance" block runs as written (on 3 steps instead of the whole maneuver)."""
    section = README.split("## API at a glance", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    assert "simulate(ctrl, scenario)" in code
    code = re.sub(r"simulate\((\w+), scenario\)", r"simulate(\1, scenario, n_steps=3)", code)
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)  # noqa: S102 - our own README
    assert namespace["result"].summary()["n_steps"] == 3


# ============================================================================ the students' distributions (issue 11)
KEY = REPO / "grader_key"
MARKER_LINES = ("### BEGIN" + " SOLUTION", "### END" + " SOLUTION")  # in two pieces: this file is no leak


def _key_needles() -> dict[str, str]:
    """What of the answer key must never be in a distribution, computed here independently of the grader."""
    needles = {}
    for hidden in sorted(KEY.glob("*/hidden.py")):
        seed = re.search(r"^SEED\s*=\s*(\S+)", hidden.read_text(), re.M).group(1)
        needles[f"{hidden.parent.name}: hidden seed"] = seed
        needles[f"{hidden.parent.name}: hidden seed in decimal"] = str(int(seed.replace("_", ""), 0))
    for source in sorted(KEY.glob("*/source.py")):
        block, inside = [], False
        for line in source.read_text().splitlines():
            if line.strip() == MARKER_LINES[0]:
                block, inside = [], True
            elif line.strip() == MARKER_LINES[1]:
                inside = False
                lines = [s for s in block if len(s) > 3]
                for i in range(len(lines) - 2):
                    needles[f"{source.parent.name}: solution lines {lines[i]!r}..."] = "\n".join(lines[i:i + 3])
            elif inside:
                block.append(line.strip())
    return needles


def _members(path: Path) -> dict[str, bytes]:
    import tarfile
    import zipfile

    if path.suffix in (".whl", ".zip"):
        with zipfile.ZipFile(path) as zf:
            return {i.filename: zf.read(i) for i in zf.infolist() if not i.is_dir()}
    with tarfile.open(path) as tf:
        return {i.name: tf.extractfile(i).read() for i in tf.getmembers() if i.isfile()}


def _leaks(members: dict[str, bytes], needles: dict[str, str]) -> list[str]:
    out = []
    for name, data in members.items():
        if "grader_key" in name or name.endswith(("/source.py", "/hidden.py")):
            out.append(f"{name}: a file of the answer key")
        text = data.decode("utf-8", errors="replace")
        stripped = [line.strip() for line in text.splitlines()]
        if any(m in stripped for m in MARKER_LINES):
            out.append(f"{name}: a solution marker line")
        flat = "\n".join(s for s in stripped if len(s) > 3)
        out += [f"{name}: {label}" for label, needle in needles.items() if needle in flat or needle in text]
    return out


@pytest.fixture(scope="module")
def distributions(tmp_path_factory):
    """The wheel and the sdist, built from a clean copy of this checkout by the project's own backend."""
    from contractive_mpc.grader.instructor.release import build_sdist, build_wheel, clean_copy

    d = tmp_path_factory.mktemp("dist")
    src = clean_copy(REPO, d / "src")
    assert (src / "grader_key").is_dir()  # the key is there to be left out
    return {"wheel": build_wheel(src, d / "wheel"), "sdist": build_sdist(src, d / "sdist")}


@pytest.mark.parametrize("kind", ["wheel", "sdist"])
def test_students_distributions_hold_no_solution_hidden_check_or_seed(distributions, kind):
    members = _members(distributions[kind])
    names = "\n".join(members)
    # What students need is there: the handouts, the public checks and their data, the grader.
    for needed in ("contractive_mpc/grader/homework/handouts/pendulum_jacobians.py",
                   "contractive_mpc/grader/homework/public.py",
                   "contractive_mpc/grader/homework/handouts/public_expected.py",
                   "contractive_mpc/grader/homework/checks.py"):
        assert needed in names, needed
    needles = _key_needles()
    assert len(needles) > 20  # every exercise contributes its seed and solution lines
    assert _leaks(members, needles) == []
    from contractive_mpc.grader.instructor.key import AnswerKey
    from contractive_mpc.grader.instructor.release import public_text, scan_archive

    assert scan_archive(distributions[kind], AnswerKey.locate(KEY), public_text(REPO)) == []


def test_the_leak_scans_find_a_key_that_slipped_in(tmp_path):
    """The controls of the test above: both scans report a key file, a marker line and a seed."""
    import zipfile

    from contractive_mpc.grader.instructor.key import AnswerKey
    from contractive_mpc.grader.instructor.release import scan_archive

    bad = tmp_path / "bad.whl"
    source = (KEY / "tube_worst_case" / "source.py").read_bytes()
    with zipfile.ZipFile(bad, "w") as zf:
        zf.writestr("contractive_mpc/grader/assignments/tube_worst_case/source.py", source)
        zf.writestr("contractive_mpc/notes.py", "x = 1\n    " + MARKER_LINES[0] + "\n")
        zf.writestr("contractive_mpc/seed.py", (KEY / "pendulum_jacobians" / "hidden.py").read_text())
    members = _members(bad)
    leaks = _leaks(members, _key_needles())
    assert any("a file of the answer key" in x for x in leaks)
    assert any("notes.py: a solution marker line" in x for x in leaks)
    assert any("seed.py: pendulum_jacobians: hidden seed" in x for x in leaks)
    hits = scan_archive(bad, AnswerKey.locate(KEY))
    assert any("tube_worst_case: source.py (whole file)" in h for h in hits)
    assert any("notes.py: a solution marker line" in h for h in hits)
    assert any("pendulum_jacobians: hidden seed as written" in h for h in hits)


def test_sdist_excludes_the_key_by_manifest_and_the_wheel_by_package_find():
    manifest = (REPO / "MANIFEST.in").read_text()
    assert "prune grader_key" in manifest and "prune tests" in manifest
    find = PYPROJECT["tool"]["setuptools"]["packages"]["find"]
    assert find["include"] == ["contractive_mpc*"] and "grader_key*" in find["exclude"]
    assert not (REPO / "contractive_mpc" / "grader" / "assignments").exists()
