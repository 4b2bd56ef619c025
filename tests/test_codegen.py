"""Claims about the compiled rollout Jacobians (contractive_mpc.codegen, DiscreteModel(compiled=...)).

The quadcopter's functions are compiled once per session (N = 3 and N = 10, about 3 s each) into a private
temporary cache; every behaviour test uses the pendulum, whose library compiles in a fraction of a second, in a
cache folder of its own. No test times anything.
"""

from __future__ import annotations

import os
import platform
import shutil
import stat
import subprocess
import sys
import textwrap
import warnings

import numpy as np
import pytest

from contractive_mpc import codegen
from contractive_mpc.discretization import DiscreteModel
from contractive_mpc.grader.public import SANDBOX_ENV
from contractive_mpc.models import Pendulum, Quadcopter

needs_cc = pytest.mark.skipif(codegen.compiler() is None, reason="no C compiler on this machine")
posix_only = pytest.mark.skipif(not hasattr(os, "geteuid"), reason="ownership checks are POSIX")


def _private(path):
    os.chmod(path, 0o700)
    return path


@pytest.fixture(scope="session")
def quad_cache(tmp_path_factory):
    return _private(tmp_path_factory.mktemp("codegen-quad"))


@pytest.fixture(scope="session")
def quad_models(quad_cache):
    """A VM model and a compiled one of the quadcopter, the latter compiled at N = 3 and N = 10 once."""
    if codegen.compiler() is None:
        pytest.skip("no C compiler on this machine")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(codegen.CACHE_ENV, str(quad_cache))
        compiled = DiscreteModel(Quadcopter(), compiled=True)
        modes = compiled.compile_rollouts([3, 10])
    return DiscreteModel(Quadcopter(), compiled=False), compiled, modes


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A fresh private cache folder for this test, chosen by the environment variable; notices reset."""
    folder = tmp_path / "cache"
    folder.mkdir(mode=0o700)
    _private(folder)
    monkeypatch.setenv(codegen.CACHE_ENV, str(folder))
    monkeypatch.delenv(codegen.COMPILE_ENV, raising=False)
    monkeypatch.delenv(SANDBOX_ENV, raising=False)
    monkeypatch.setattr(codegen, "_warned", set())
    return folder


def _pendulum_inputs(n, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-1, 1, 2), rng.uniform(-2, 2, (n, 1)), rng.uniform(-0.5, 0.5, (n, 1))


def _assert_same(a, b, exact=False):
    for name, p, q in zip(("x", "A", "B_u", "B_d"), a, b, strict=True):
        if exact:
            np.testing.assert_array_equal(p, q, err_msg=name)
        else:
            np.testing.assert_allclose(p, q, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(q).max()), err_msg=name)


def _library_files(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".so"))


# --- compiled equals the virtual machine --------------------------------------------------------------------


@needs_cc
@pytest.mark.parametrize("N", [3, 10])
def test_compiled_rollout_jacobians_equal_the_virtual_machine(quad_models, N):
    """x, A, B_u, B_d of the compiled library equal CasADi's VM to 1e-12 at 25 points across the flight envelope;
    on x86-64 they are bit-identical (-ffp-contract=off: no fused multiply-add, the VM's rounding)."""
    vm, compiled, modes = quad_models
    assert modes == {3: "compiled", 10: "compiled"}
    assert compiled.rollout_mode(N) == "compiled"
    q = Quadcopter()
    lo, hi = q.state_envelope
    rng = np.random.default_rng(N)
    for _ in range(25):
        x0 = rng.uniform(lo, hi)
        u = rng.uniform(q.input_lower, q.input_upper, (N, 4))
        d = rng.uniform(-1, 1, (N, 3))
        a, b = compiled.rollout_jacobians(x0, u, d), vm.rollout_jacobians(x0, u, d)
        _assert_same(a, b, exact=platform.machine() in ("x86_64", "AMD64"))
    assert vm.rollout_mode(N) == "vm"


@needs_cc
def test_the_buffer_evaluation_equals_the_function_call_path(quad_models):
    """The FunctionBuffer path with its index maps gives what CasADi's own call and .full() give."""
    vm, _, _ = quad_models
    q = Quadcopter()
    N = 3
    x0 = np.zeros(12)
    x0[9:] = [0.4, -0.3, 0.2]
    u, d = q.hover_speed * np.ones((N, 4)) * [1.0, 1.1, 0.9, 1.05], np.full((N, 3), 0.3)
    X, A, Bu, Bd = (m.full() for m in vm.rollout_function(N)(x0, u.T, d.T))
    ref = (np.vstack([x0, X.T]), *(M.reshape(12, N, c).transpose(1, 0, 2) for M, c in ((A, 12), (Bu, 4), (Bd, 3))))
    _assert_same(vm.rollout_jacobians(x0, u, d), ref, exact=True)


# --- the cache ----------------------------------------------------------------------------------------------


@needs_cc
def test_a_second_model_loads_the_cached_library_without_compiling(quad_models, quad_cache, monkeypatch):
    """Another process's (here: another model's) first call at a cached horizon loads the library at once, in
    "auto" mode too, and never runs the compiler."""
    monkeypatch.setenv(codegen.CACHE_ENV, str(quad_cache))
    monkeypatch.delenv(codegen.COMPILE_ENV, raising=False)
    monkeypatch.delenv(SANDBOX_ENV, raising=False)

    def no_compiler(*args, **kwargs):
        raise AssertionError("the compiler ran although the library is cached")

    monkeypatch.setattr(codegen, "_run_compiler", no_compiler)
    for mode in (True, "auto"):
        dm = DiscreteModel(Quadcopter(), compiled=mode)
        dm.rollout_jacobians(np.zeros(12), np.full((3, 4), 200.0), np.zeros((3, 3)))
        assert dm.rollout_mode(3) == "compiled"


@needs_cc
def test_parallel_workers_compile_a_library_once_and_all_load_it(cache):
    """Three processes that want the same library at the same moment: one runs the compiler, the others wait for
    it and load its library (lock, build in a private folder, atomic rename); one library, no build folder left.
    A fourth process, started afterwards, loads it without compiling."""
    code = textwrap.dedent("""
        import numpy as np
        import contractive_mpc.codegen as cg
        from contractive_mpc import DiscreteModel, Pendulum
        calls = []
        run = cg._run_compiler
        cg._run_compiler = lambda *a, **k: (calls.append(1), run(*a, **k))[1]
        dm = DiscreteModel(Pendulum(), compiled=True)
        dm.rollout_jacobians(np.zeros(2), np.zeros((5, 1)), np.zeros((5, 1)))
        print(dm.rollout_mode(5), len(calls))
    """)
    env = {**os.environ, codegen.CACHE_ENV: str(cache)}
    procs = [subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True)
             for _ in range(3)]
    outs = [p.communicate(timeout=300)[0].split() for p in procs]
    assert [o[0] for o in outs] == ["compiled"] * 3
    assert sum(int(o[1]) for o in outs) == 1
    assert len(_library_files(cache)) == 1
    assert not list(cache.glob(".build-*"))
    later = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert later.stdout.split() == ["compiled", "0"]


def test_the_cache_key_follows_content_horizon_and_flags():
    """Same content, same key; another sampling period (other content), horizon or flags, another key."""
    a, b = DiscreteModel(Pendulum(), compiled=False), DiscreteModel(Pendulum(), compiled=False)
    c = DiscreteModel(Pendulum(), Ts=0.05, compiled=False)
    key = codegen.cache_key(a.rollout_function(3), 3)
    assert key == codegen.cache_key(b.rollout_function(3), 3)
    assert key != codegen.cache_key(c.rollout_function(3), 3)
    assert key != codegen.cache_key(a.rollout_function(4), 4)
    assert key != codegen.cache_key(a.rollout_function(3), 3, flags=("-O3", *codegen.CFLAGS[1:]))


def test_the_cache_folder_is_chosen_by_environment(monkeypatch, tmp_path):
    monkeypatch.setenv(codegen.CACHE_ENV, str(tmp_path / "mine"))
    assert codegen.cache_dir() == tmp_path / "mine"
    monkeypatch.delenv(codegen.CACHE_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert codegen.cache_dir() == tmp_path / "xdg" / "contractive_mpc"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/path")  # ignored, as the XDG specification says
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert codegen.cache_dir() == tmp_path / "home" / ".cache" / "contractive_mpc"


@needs_cc
@posix_only
def test_the_cache_folder_is_created_private(tmp_path, monkeypatch):
    folder = tmp_path / "new" / "cache"
    monkeypatch.setenv(codegen.CACHE_ENV, str(folder))
    dm = DiscreteModel(Pendulum(), compiled=True)
    dm.rollout_jacobians(*_pendulum_inputs(2))
    assert dm.rollout_mode(2) == "compiled"
    assert stat.S_IMODE(folder.stat().st_mode) & 0o077 == 0
    (library,) = folder.glob("*.so")
    assert library.stat().st_uid == os.geteuid()
    assert stat.S_IMODE(library.stat().st_mode) & 0o022 == 0


# --- the background compile ---------------------------------------------------------------------------------


@needs_cc
def test_auto_runs_the_vm_while_compiling_in_the_background_then_switches(cache):
    """compiled="auto" on an empty cache answers the first call from the VM at once, compiles meanwhile, and uses
    the library after it is ready; the numbers are the same before and after."""
    dm = DiscreteModel(Pendulum())
    args = _pendulum_inputs(6)
    before = dm.rollout_jacobians(*args)
    assert dm.rollout_mode(6) in ("vm, compiling", "compiled")  # a fast machine may be done already
    if 6 in dm._pending:
        dm._pending[6][1].result(timeout=300)
    after = dm.rollout_jacobians(*args)
    assert dm.rollout_mode(6) == "compiled"
    _assert_same(after, before, exact=platform.machine() in ("x86_64", "AMD64"))
    _assert_same(after, DiscreteModel(Pendulum(), compiled=False).rollout_jacobians(*args))


def test_auto_stays_on_the_vm_when_switched_off_or_in_the_grader_sandbox(cache, monkeypatch):
    """CONTRACTIVE_MPC_COMPILE=0, or the autograder's sandbox (whose HOME is new at every run): no compile, no
    file, no notice."""
    assert codegen._SANDBOX_ENV == SANDBOX_ENV  # the sandbox flag codegen reads is the one the grader sets
    for var, value in ((codegen.COMPILE_ENV, "0"), (SANDBOX_ENV, "1")):
        with monkeypatch.context() as mp:
            mp.setenv(var, value)
            dm = DiscreteModel(Pendulum())
            with warnings.catch_warnings():
                warnings.simplefilter("error")
                dm.rollout_jacobians(*_pendulum_inputs(3))
            assert dm.rollout_mode(3) == "vm"
    assert list(cache.iterdir()) == []


def test_compile_rollouts_returns_the_mode_of_each_horizon(cache):
    if codegen.compiler() is None:
        with pytest.raises(codegen.CompileError, match="no C compiler"):
            DiscreteModel(Pendulum(), compiled=False).compile_rollouts(2)
        return
    dm = DiscreteModel(Pendulum(), compiled=False)
    assert dm.rollout_mode(2) == "not built"
    assert dm.compile_rollouts([2, 3]) == {2: "compiled", 3: "compiled"}


# --- fallbacks ----------------------------------------------------------------------------------------------


def test_without_a_compiler_the_vm_runs_after_one_notice(cache, monkeypatch):
    monkeypatch.setattr(codegen, "compiler", lambda: None)
    dm = DiscreteModel(Pendulum(), compiled=True)
    with pytest.warns(codegen.CompiledCodeWarning, match="no C compiler") as record:
        out = dm.rollout_jacobians(*_pendulum_inputs(2))
        dm.rollout_jacobians(*_pendulum_inputs(3))  # another horizon: no second notice
    assert len(record) == 1
    assert dm.rollout_mode(2) == dm.rollout_mode(3) == "vm"
    _assert_same(out, DiscreteModel(Pendulum(), compiled=False).rollout_jacobians(*_pendulum_inputs(2)), exact=True)


@needs_cc
def test_a_failing_compiler_leaves_the_vm_and_a_clean_cache(cache, monkeypatch):
    monkeypatch.setenv("CC", "false")  # exists, exits with status 1
    dm = DiscreteModel(Pendulum(), compiled=True)
    with pytest.warns(codegen.CompiledCodeWarning, match="exited with status 1"):
        dm.rollout_jacobians(*_pendulum_inputs(2))
    assert dm.rollout_mode(2) == "vm"
    assert _library_files(cache) == [] and not list(cache.glob(".build-*"))
    with pytest.raises(codegen.CompileError, match="status 1"):  # asked for explicitly: the error itself
        dm.compile_rollouts(2)


def test_a_cache_folder_that_cannot_be_created_leaves_the_vm(tmp_path, monkeypatch):
    """A cache under a regular file cannot be created, even by root (the usual read-only case)."""
    if codegen.compiler() is None:
        pytest.skip("no C compiler on this machine")
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    monkeypatch.setenv(codegen.CACHE_ENV, str(blocker / "cache"))
    monkeypatch.setattr(codegen, "_warned", set())
    dm = DiscreteModel(Pendulum(), compiled=True)
    with pytest.warns(codegen.CompiledCodeWarning, match="cannot be created"):
        dm.rollout_jacobians(*_pendulum_inputs(2))
    assert dm.rollout_mode(2) == "vm"


@needs_cc
def test_a_library_of_another_function_under_the_key_is_refused_and_removed(cache):
    """Signature and probe-point checks: a library built for another function is not used, and it is deleted."""
    other = DiscreteModel(Pendulum(), compiled=True)
    other.compile_rollouts(2)
    (built,) = cache.glob("*.so")
    dm = DiscreteModel(Pendulum(), compiled=True)
    target = codegen.library_path(dm.rollout_function(3), codegen.cache_key(dm.rollout_function(3), 3),
                                  cache)
    shutil.copy(built, target)
    os.chmod(target, 0o700)
    with pytest.raises(codegen.CompileError, match="signature differs") as info:
        codegen.load_cached(dm.rollout_function(3), 3)
    assert info.value.reason == "library differs"
    assert not target.exists()


# --- security: nothing is loaded from a folder someone else can write ---------------------------------------


def _plant(folder, marker, dm, n):
    """A shared library whose constructor writes ``marker`` when it is loaded, at the path of dm's library."""
    fn = dm.rollout_function(n)
    path = codegen.library_path(fn, codegen.cache_key(fn, n), folder)
    source = folder.parent / "planted.c"
    source.write_text(textwrap.dedent(f"""
        #include <stdio.h>
        __attribute__((constructor)) static void planted(void) {{
            FILE *f = fopen("{marker}", "w");
            if (f) {{ fputs("executed", f); fclose(f); }}
        }}
    """))
    subprocess.run([*codegen.compiler(), "-shared", "-fPIC", "-o", str(path), str(source)], check=True)
    os.chmod(path, 0o700)
    return path


@needs_cc
@posix_only
def test_a_planted_library_in_a_private_cache_would_run_so_the_refusals_below_are_meaningful(cache, tmp_path):
    """Control: in a private cache the planted library IS loaded (its constructor writes the marker), then refused
    for not holding the function. So a missing marker below means "never loaded"."""
    marker = tmp_path / "marker"
    dm = DiscreteModel(Pendulum(), compiled="auto")
    _plant(cache, marker, dm, 2)
    with pytest.warns(codegen.CompiledCodeWarning, match="cannot be loaded"):
        dm.rollout_jacobians(*_pendulum_inputs(2))
    assert marker.read_text() == "executed"


def _world_writable_folder(cache, tmp_path, monkeypatch):
    os.chmod(cache, 0o777)


def _group_writable_folder(cache, tmp_path, monkeypatch):
    os.chmod(cache, 0o770)


def _foreign_folder(cache, tmp_path, monkeypatch):
    if os.geteuid() == 0:
        os.chown(cache, 65534, 65534)  # nobody
    else:  # an unprivileged test cannot give a folder away: pretend to be another user instead
        real = os.geteuid()
        monkeypatch.setattr(codegen, "_euid", lambda: real + 1)


def _writable_library(cache, tmp_path, monkeypatch):
    for lib in cache.glob("*.so"):
        os.chmod(lib, 0o777)


def _symlinked_library(cache, tmp_path, monkeypatch):
    for lib in cache.glob("*.so"):
        elsewhere = tmp_path / "elsewhere.so"
        shutil.move(lib, elsewhere)
        os.symlink(elsewhere, lib)


def _writable_parent(cache, tmp_path, monkeypatch):
    os.chmod(cache.parent, 0o777)  # no sticky bit: anyone may rename the cache away and put another in its place


@needs_cc
@posix_only
@pytest.mark.parametrize("tamper", [_world_writable_folder, _group_writable_folder, _foreign_folder,
                                    _writable_library, _symlinked_library, _writable_parent])
def test_a_planted_library_in_a_cache_others_could_write_is_never_loaded(cache, tmp_path, monkeypatch, tamper):
    """The sandbox user can write every world-writable folder; root must not execute what it finds there. The
    library is refused before it is opened by the loader (no marker), the VM runs, and the notice says why."""
    marker = tmp_path / "marker"
    dm = DiscreteModel(Pendulum(), compiled="auto")
    _plant(cache, marker, dm, 2)
    tamper(cache, tmp_path, monkeypatch)
    try:
        with pytest.warns(codegen.CompiledCodeWarning, match="not private"):
            out = dm.rollout_jacobians(*_pendulum_inputs(2))
        assert not marker.exists(), "the planted library was loaded"
        assert dm.rollout_mode(2) in ("vm", "vm, compiling")
        with pytest.raises(codegen.UnsafeCacheError):
            codegen.load_cached(dm.rollout_function(2), 2)
        assert not marker.exists()
        _assert_same(out, DiscreteModel(Pendulum(), compiled=False).rollout_jacobians(*_pendulum_inputs(2)))
    finally:
        os.chmod(cache.parent, 0o700)
        if os.geteuid() == 0:
            os.chown(cache, 0, 0)


@posix_only
def test_check_private_dir_accepts_a_private_folder_under_a_sticky_tmp(tmp_path):
    sticky = tmp_path / "sticky"
    sticky.mkdir()
    os.chmod(sticky, 0o1777)  # like /tmp: others may create, not rename or delete, entries
    mine = sticky / "cache"
    mine.mkdir(mode=0o700)
    assert codegen.check_private_dir(mine) == mine.resolve()


# --- the command line ---------------------------------------------------------------------------------------


def test_the_command_line_shows_the_cache(cache, capsys):
    from contractive_mpc.__main__ import main

    assert main(["codegen", "--info"]) == 0
    out = capsys.readouterr().out
    assert str(cache) in out and "0 libraries" in out


def test_the_command_line_compiles_through_the_public_rollout_function(cache, capsys):
    """`python -m contractive_mpc codegen --horizons 2` compiles the function DiscreteModel.rollout_function(2) names:
    the library it prints is the one load_cached then finds for that function (or it says why it could not)."""
    from contractive_mpc.__main__ import main

    status = main(["codegen", "--horizons", "2"])
    captured = capsys.readouterr()
    fn = DiscreteModel(Quadcopter(), compiled=False).rollout_function(2)
    if status == 0:
        path = codegen.library_path(fn, codegen.cache_key(fn, 2), cache)
        assert str(path) in captured.out and path.exists()
        assert codegen.load_cached(fn, 2) is not None
    else:
        assert status == 1 and "N = 2: not compiled" in captured.err


def test_the_old_module_command_still_runs_and_says_where_it_went(cache):
    command = [sys.executable, "-W", "always::DeprecationWarning", "-m", "contractive_mpc.codegen", "--info"]
    proc = subprocess.run(command, env={**os.environ, codegen.CACHE_ENV: str(cache)}, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0 and str(cache) in proc.stdout
    assert "python -m contractive_mpc codegen" in proc.stderr
