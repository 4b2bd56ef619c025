"""The program that runs one submission inside the sandbox.

The grader executes this file's text with ``python -I -S -B -u -c <text> <channel fd>`` in a
fresh working directory that holds only a copy of the submission, as an unprivileged user
and without network when the grader is root (see :mod:`contractive_mpc.grader.isolation.sandbox`). It
uses the standard library only until step 3. In order, it

1. reads the job (JSON on stdin: token, limits, code cells, instances, exercise, ...) and
   closes stdin;
2. lowers its resource limits (address space, CPU time, file size, processes), so that the
   submission cannot raise them again;
3. adds the grader's site-packages and imports the package, every handout (the helpers they
   hand out may import more of the package later) and the exercise's driver;
4. installs the guards: the import hook (:class:`ImportGuard`) that refuses the package
   modules the exercise forbids and keeps the handed-out helpers importable; filtered views
   of the package's modules in ``sys.modules`` (so ``sys.modules[...]`` gives the submission
   the same filtered view as an import); and an audit hook (:class:`AuditGuard`, which
   cannot be removed) that refuses to open the answer key and the forbidden modules' files
   (``importlib.util.spec_from_file_location``, ``open(...)`` then ``exec``) and records the
   introspection that reaches past the guards (``gc``, frames, ``ctypes``);
5. executes the code cells (parsed by the grader, sent in the job) in one module namespace
   called ``submission``, each in ``try/except BaseException`` and within its own time limit
   (:class:`CallTimer`), so that an error, a ``sys.exit`` or an endless loop in one cell does
   not stop the others;
6. calls the student's functions on every instance through the handout's ``run_call``, each
   call within its own time limit (one that runs out sends ``timeout`` instead of an answer), and
   sends each answer as one JSON line, tagged with the per-run token, on the dedicated
   channel (a pipe inherited as file descriptor ``argv[1]``; stdout and stderr are only
   captured as text and never read as results);
7. ends with ``os._exit(0)`` (no ``atexit`` handler of the submission runs); exit status
   :data:`CHANNEL_LOST` when the submission closed the channel (``os.closerange``),
   :data:`FATAL` when the harness itself failed.

Nothing here computes a score: answers are plain data, and the checks run in the grader's
process. Everything the submission can do to this process (patch numpy, cvxpy, this
module, write to the channel, exit early) only changes the data that comes back, which the
grader compares with the reference's on instances the submission cannot predict.
"""

import json
import os
import sys

#: Exit status when the harness itself failed (reported as a "fatal" event when possible).
FATAL = 3
#: Exit status when the results channel was closed under the harness (by the submission).
CHANNEL_LOST = 4
#: Audit events recorded for the instructor while submission code runs (they reach past the guards).
RECORDED_EVENTS = ("gc.get_objects", "gc.get_referrers", "gc.get_referents", "ctypes.dlopen", "ctypes.dlsym",
                   "sys._current_frames", "sys.setprofile", "sys.settrace", "object.__setattr__")


def _limit(resource, which, value):
    soft, hard = resource.getrlimit(which)
    if hard != resource.RLIM_INFINITY:
        value = min(value, hard)
    resource.setrlimit(which, (value, value))


def apply_limits(limits):
    """Lower the resource limits of this process (hard = soft: they cannot be raised again)."""
    import resource
    import signal

    _limit(resource, resource.RLIMIT_AS, int(limits["memory_mb"]) * 2**20)
    _limit(resource, resource.RLIMIT_CPU, int(limits["cpu_seconds"]))
    _limit(resource, resource.RLIMIT_FSIZE, int(limits["file_mb"]) * 2**20)
    _limit(resource, resource.RLIMIT_CORE, 0)
    _limit(resource, resource.RLIMIT_NOFILE, 512)
    if limits.get("processes"):
        _limit(resource, resource.RLIMIT_NPROC, int(limits["processes"]))
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # an oversized write fails with an error instead


class ImportGuard:
    """Refuses, for code of the submission only, the modules an exercise forbids.

    A name is refused when it is (or is under) one of ``forbidden`` and not under one of
    ``allowed``. Package modules reach the submission as read-only views whose attributes
    are filtered the same way: a submodule that is refused, or an object defined in a
    refused module, is hidden, unless the handout lists it in its ``__all__`` (that is how a
    helper is handed out). Imports made by library code are not affected.

    The same views replace the package's modules in ``sys.modules`` (:meth:`install_views`).
    A view filters only for code of the submission (:meth:`from_submission`): the package's
    own code, reaching the same module through ``sys.modules`` for a lazy import, sees the
    real attributes.

    This is a guard rail with a clear message, not a security boundary: introspection
    (``gc``, ``__subclasses__``, a function's ``__globals__``) reaches every object of the
    process. What protects the grade is that the score is computed elsewhere, on instances
    the submission cannot predict; what the instructor can do about the rest is in the
    instructor guide (docs/instructor.md).
    """

    def __init__(self, forbidden, allowed, exporters, exercise, handout_name, helpers):
        import builtins
        import importlib

        self.forbidden = tuple(forbidden)
        self.allowed = tuple(allowed)
        self.exporters = {k: set(v) for k, v in exporters.items()}
        self.exercise, self.handout_name, self.helpers = exercise, handout_name, list(helpers)
        self.refused = []
        self._views = {}
        self._builtins, self._importlib = builtins, importlib
        self._real_import = builtins.__import__
        self._real_import_module = importlib.import_module
        self.namespace = None
        self.trusted_globals = ()

    def from_submission(self, frame):
        """Whether ``frame`` runs code of the submission (its cells, or code it compiled itself)."""
        g = frame.f_globals
        if any(g is t for t in self.trusted_globals):
            return False
        if g is self.namespace or g.get("__name__") == "submission":
            return True
        name = frame.f_code.co_filename
        return name.startswith("<") and not name.startswith("<frozen ")

    def install_views(self, modules):
        """Replace the package's entries of ``modules`` (``sys.modules``) by their views."""
        for name in [n for n in list(modules) if n == "contractive_mpc" or n.startswith("contractive_mpc.")]:
            real = modules[name]
            if real is not None and not isinstance(real, _VIEW_TYPES):
                modules[name] = self.wrap(real)

    @staticmethod
    def _under(name, prefixes):
        return any(name == p or name.startswith(p + ".") for p in prefixes)

    def refuses(self, name):
        """Whether the module ``name`` is refused (parents of allowed modules stay reachable)."""
        if not self._under(name, self.forbidden) or self._under(name, self.allowed):
            return False
        return not any(a.startswith(name + ".") for a in self.allowed)

    def message(self, what):
        if what.startswith("contractive_mpc.grader"):
            return f"{what} belongs to the grader and cannot be imported by a submission."
        helpers = ", ".join(self.helpers) or "none"
        return (f"{what} cannot be used while grading {self.exercise!r}: the package computes there what this "
                f"exercise asks you to write. Write it with numpy/cvxpy and the helpers handed out in "
                f"{self.handout_name} ({helpers}).")

    def _refuse(self, name, shown=None):
        self.refused.append(name)
        raise ImportError(self.message(shown or name), name=name)

    def install(self):
        self._builtins.__import__ = self._import
        self._importlib.import_module = self._import_module

    @staticmethod
    def _from_submission(globals_):
        return isinstance(globals_, dict) and globals_.get("__name__") == "submission"

    def _import(self, name, globals=None, locals=None, fromlist=(), level=0):
        if level or not self._from_submission(globals):
            return self._real_import(name, globals, locals, fromlist, level)
        if self.refuses(name):
            self._refuse(name)
        module = self._real_import(name, globals, locals, fromlist, level)
        if fromlist and module.__name__.split(".")[0] == "contractive_mpc":
            for item in fromlist:
                if item == "*":
                    continue
                full = f"{module.__name__}.{item}"
                if self.refuses(full):
                    self._refuse(full)
                if hasattr(module, item):
                    try:
                        self.filter(module, item, getattr(module, item))
                    except AttributeError:
                        self._refuse(full, f"{full} (defined in {self._owner(getattr(module, item))})")
        return self.wrap(module)

    def _import_module(self, name, package=None):
        if self._from_submission(sys._getframe(1).f_globals):
            absolute = self._importlib.util.resolve_name(name, package) if name.startswith(".") else name
            if self.refuses(absolute):
                self._refuse(absolute)
            return self.wrap(self._real_import_module(name, package))
        return self._real_import_module(name, package)

    @staticmethod
    def _owner(value):
        try:
            owner = getattr(value, "__module__", None)
        except Exception:
            return None
        return owner if isinstance(owner, str) else None

    def filter(self, module, attr, value):
        """``value`` (the attribute ``attr`` of ``module``) as the submission may see it."""
        from types import ModuleType

        if isinstance(value, ModuleType):
            if value.__name__.split(".")[0] != "contractive_mpc":
                return value
            if self.refuses(value.__name__):
                raise AttributeError(self.message(value.__name__))
            return self.wrap(value)
        owner = self._owner(value)
        if owner and self.refuses(owner) and attr not in self.exporters.get(module.__name__, ()):
            raise AttributeError(self.message(f"{module.__name__}.{attr} (defined in {owner})"))
        return value

    def wrap(self, module):
        """A filtered view of a package module (other modules are returned as they are)."""
        if module.__name__.split(".")[0] != "contractive_mpc":
            return module
        view = self._views.get(module.__name__)
        if view is None:
            view = self._views[module.__name__] = _make_view(module, self)
        return view


_VIEW_TYPES = ()


def _make_view(real, guard):
    from types import ModuleType

    class ModuleView(ModuleType):
        """The submission's view of a package module (attributes filtered by the guard)."""

        def __getattr__(self, attr):
            if not guard.from_submission(sys._getframe(1)):
                return getattr(real, attr)
            if attr == "__all__":
                return [n for n in getattr(real, "__all__", ()) if self._allows(n)]
            return guard.filter(real, attr, getattr(real, attr))

        def _allows(self, attr):
            try:
                guard.filter(real, attr, getattr(real, attr))
            except AttributeError:
                return False
            return True

        def __dir__(self):
            return [a for a in dir(real) if self._allows(a)]

    global _VIEW_TYPES
    _VIEW_TYPES = (*_VIEW_TYPES, ModuleView)
    view = ModuleView(real.__name__, real.__doc__)
    for key in ("__file__", "__path__", "__package__", "__spec__", "__loader__"):
        if hasattr(real, key):
            view.__dict__[key] = getattr(real, key)
    return view


class AuditGuard:
    """An audit hook (PEP 578) for the time the submission's code runs.

    * Refuses to open any file under ``blocked`` (the answer key; the package's own folder,
      whose modules are all loaded before the submission runs): the open fails with
      ``PermissionError`` and is recorded. This stops loading a forbidden module from its
      file (``importlib.util.spec_from_file_location``, ``importlib.reload``, ``open`` then
      ``exec``) and reading the reference solutions when file permissions do not.
    * Refuses to start programs (``subprocess``, ``os.system``, ``os.exec*``,
      ``os.posix_spawn``): a fresh interpreter would have no guard at all.
    * Counts the events of :data:`RECORDED_EVENTS` (``gc``, ``ctypes``, patching classes),
      which reach past the guards, for the instructor's report.

    An audit hook cannot be removed from Python; ``ctypes`` can still rewrite the process's
    memory, which is why its use is recorded.
    """

    EXEC_EVENTS = ("subprocess.Popen", "os.system", "os.exec", "os.posix_spawn", "os.spawn", "pty.spawn")

    def __init__(self, blocked, recorded=RECORDED_EVENTS):
        self.blocked = tuple(os.path.realpath(b) for b in blocked)
        self.recorded = frozenset(recorded)
        self.active = False
        self.refused = []
        self.events = {}
        self._busy = False

    def blocks(self, path):
        """Whether opening ``path`` is refused.

        A relative path is also refused when one of its components is the name of a closed
        folder: the audit event does not say which folder descriptor (``dir_fd``) it is
        relative to, and ``os.open("pkg/file.py", dir_fd=parent)`` must not get past.
        """
        real = os.path.realpath(path)
        if any(real == b or real.startswith(b + os.sep) for b in self.blocked):
            return True
        if not os.path.isabs(path):
            parts = set(os.path.normpath(path).split(os.sep))
            return any(os.path.basename(b) in parts for b in self.blocked)
        return False

    def _note(self, what):
        if len(self.refused) < 50 and what not in self.refused:
            self.refused.append(what)

    def _from_linecache(self):
        frame = sys._getframe(2)
        while frame is not None:
            if frame.f_code.co_filename.endswith(("linecache.py", "traceback.py")):
                return True
            frame = frame.f_back
        return False

    def __call__(self, event, args):
        if not self.active or self._busy:
            return
        if event == "open":
            target = args[0] if args else None
            if target is None or isinstance(target, int):
                return
            self._busy = True
            try:
                path = os.fsdecode(target)
                hit = self.blocks(path)
            except Exception:  # a path that cannot even be decoded cannot name a closed file
                path, hit = repr(target), False
            try:
                quiet = hit and self._from_linecache()
            except Exception:
                quiet = False
            finally:
                self._busy = False
            if hit:
                if not quiet:
                    self._note(f"open {path}")
                raise PermissionError(13, "the grader does not let a submission open this file while grading "
                                          "(use what the exercise hands out)", path)
        elif event in self.EXEC_EVENTS:
            self._note(f"{event} {str(args[0])[:120] if args else ''}".strip())
            raise PermissionError(13, f"starting programs ({event}) is not allowed while grading")
        elif event in self.recorded:
            self.events[event] = self.events.get(event, 0) + 1


def read_cells(path, text):
    """The code cells of a submission as ``(file name, code)`` pairs, in order.

    A notebook gives its code cells (IPython ``%`` and ``!`` lines removed), named
    ``<code cell K (cell N)>``: K counts the code cells only, N every cell of the notebook
    (Markdown ones too), so that either way of counting finds it in Jupyter; a ``.py`` file
    its ``# %%`` cells (or the whole file), padded so that line numbers match the file.
    """
    if path.endswith(".ipynb"):
        nb = json.loads(text)
        out = []
        for i, cell in enumerate(nb.get("cells", []) if isinstance(nb, dict) else []):
            if not isinstance(cell, dict) or cell.get("cell_type") != "code":
                continue
            src = cell.get("source", "")
            src = "".join(str(s) for s in src) if isinstance(src, list) else str(src)
            out.append((f"<code cell {len(out) + 1} (cell {i + 1})>", _strip_magics(src)))
        return out
    lines = text.splitlines(True)
    starts = [0] + [n for n, line in enumerate(lines) if line.startswith("# %%") and n > 0]
    out = []
    for a, b in zip(starts, starts[1:] + [len(lines)], strict=True):
        out.append((path, "\n" * a + "".join(lines[a:b])))
    return out


def _strip_magics(src):
    lines = src.splitlines()
    if lines and lines[0].lstrip().startswith("%%"):
        if lines[0].split()[0] not in ("%%time", "%%timeit", "%%capture"):
            return ""
        lines = lines[1:]
    out = []
    for line in lines:
        body = line.lstrip()
        if body.startswith(("%", "!")):
            line = line[: len(line) - len(body)] + "pass  # IPython line removed by the grader"
        out.append(line)
    return "\n".join(out)


def _display(*objs, **kwargs):
    """Stand-in for IPython's ``display``: print the objects."""
    for obj in objs:
        print(repr(obj))


class OutOfTime(BaseException):  # noqa: N818 - not an error of the submission's: a stop
    """Raised in the main thread when a cell or a call runs past its own time limit."""


class CallTimer:
    """Per-cell and per-call time limits, on ``SIGALRM`` (``setitimer``).

    A cell or a call that runs past its limit is interrupted with :class:`OutOfTime` (a
    ``BaseException``, so an ``except Exception`` of the submission does not swallow it), and
    the harness goes on with the next one: a hung cell or call costs only what it should have
    answered, not the whole submission. Code that blocks inside C without returning to the
    interpreter, or that catches ``BaseException`` or replaces the signal handler, is still
    stopped by the sandbox's wall-time limit.
    """

    def __init__(self):
        import signal

        self._signal = signal
        self.armed = False
        signal.signal(signal.SIGALRM, self._alarm)

    def _alarm(self, signum, frame):
        # Raise only while a limited block runs: a signal that lands after it ended (the
        # handler runs at the next bytecode) must not hit the harness's own code.
        if self.armed:
            self.armed = False
            raise OutOfTime()

    def run(self, seconds, fn, *args):
        """``fn(*args)``, interrupted after ``seconds`` (no limit when falsy)."""
        if not seconds:
            return fn(*args)
        self.armed = True
        self._signal.setitimer(self._signal.ITIMER_REAL, float(seconds))
        try:
            return fn(*args)
        finally:
            self.armed = False
            self._signal.setitimer(self._signal.ITIMER_REAL, 0)


def _where(described):
    """`` (in f, code cell 2 (cell 4), line 3)`` of an exception described by the public checks, or ``""``."""
    i = described.find(" (in ")
    return described[i:] if i >= 0 else ""


def main():
    """Run the job read from stdin; send the answers on the channel; exit."""
    channel_fd = int(sys.argv[1])
    job = json.loads(sys.stdin.buffer.read().decode("utf-8"))
    apply_limits(job["limits"])
    devnull = os.open(os.devnull, os.O_RDONLY)
    os.dup2(devnull, 0)
    channel = os.fdopen(channel_fd, "w", encoding="utf-8")
    token, budget = job["token"], [int(job["limits"]["answer_bytes"])]

    def send(event, **data):
        line = json.dumps({"token": token, "event": event, **data})
        if len(line) + 1 > budget[0]:
            line = json.dumps({"token": token, "event": event, "case": data.get("case"), "call": data.get("call"),
                               "ok": False, "error": "the answer is larger than the grader accepts"})
        budget[0] -= len(line) + 1
        try:
            channel.write(line + "\n")
            channel.flush()
        except (OSError, ValueError):
            # The submission closed the channel (os.closerange, os.close): nothing more can be
            # sent; a distinct exit status lets the grader say so.
            os._exit(CHANNEL_LOST)

    stage = "starting"
    try:
        import site

        for d in job["site_dirs"]:
            site.addsitedir(d)
        import importlib
        import linecache
        import types

        stage = "loading the package"
        here = os.path.realpath(os.path.dirname(importlib.import_module("contractive_mpc").__file__))
        if job.get("package_dir") and here != job["package_dir"]:
            raise RuntimeError(f"the sandbox imported contractive_mpc from {here}, the grader uses "
                               f"{job['package_dir']}: grading with another copy is refused")
        for name in job.get("preload", ()):
            importlib.import_module(name)
        handout = importlib.import_module(job["handout"])
        public = importlib.import_module("contractive_mpc.grader.homework.public")
        public._SANDBOX = True
        helpers = list(getattr(handout, "__all__", ()))
        guard = ImportGuard(job["forbidden"], job["allowed"], {job["handout"]: helpers}, job["exercise"],
                            job["handout"], helpers)
        audit = AuditGuard(job.get("blocked", ()))
        sys.addaudithook(audit)
        stage = "preparing your code"
        path = job["submission"]
        cells = [(str(name), str(code)) for name, code in job["cells"]]
        module = types.ModuleType("submission")
        module.__file__ = os.path.abspath(path)
        sys.modules["submission"] = module
        ns = module.__dict__
        ns["display"] = _display
        guard.namespace, guard.trusted_globals = ns, (globals(),)
        files = sorted({name for name, _ in cells})
        errors, slow_cells = [], []
        timer = CallTimer()
        cell_seconds, call_seconds = job.get("cell_seconds"), job.get("call_seconds")
        for name, code in cells:
            linecache.cache[name] = (len(code), None, code.splitlines(True), name)
        guard.install()
        guard.install_views(sys.modules)
        audit.active = True
        stage = "running your code"
        for name, code in cells:
            try:
                timer.run(cell_seconds, exec, compile(code, name, "exec"), ns)
            except OutOfTime as exc:
                slow_cells.append(name.strip("<>"))
                errors.append(f"{name.strip('<>')}: did not finish within its time limit of {cell_seconds:g} s and "
                              f"was stopped{_where(public.describe_exception(exc, files=files))}")
            except BaseException as exc:  # noqa: B036 - SystemExit and KeyboardInterrupt too
                errors.append(f"{name.strip('<>')}: {public.describe_exception(exc, files=files)}")
        send("loaded", errors=errors[:50], cells=len(cells), slow_cells=slow_cells[:50])
        # Part by part (all instances of one function, then the next), so that a function that
        # never returns costs only its own points.
        stage = "calling your functions"
        functions = list(handout.EXERCISE.functions)
        functions += sorted({c for i in job["instances"] for c in i["calls"]} - set(functions))
        for call in functions:
            stopped = 0
            for inst in [i for i in job["instances"] if call in i["calls"]]:
                if stopped >= 2:  # a function that hangs twice would hang again: the others get the time
                    send("timeout", case=inst["id"], call=call, seconds=call_seconds, skipped=True)
                    continue
                send("start", case=inst["id"], call=call)
                try:
                    value = timer.run(call_seconds, handout.run_call, call, ns.get(call), inst)
                    line = {"ok": True, "value": value}
                    json.dumps(value)  # plain data only
                except OutOfTime as exc:
                    stopped += 1
                    send("timeout", case=inst["id"], call=call, seconds=call_seconds,
                         where=_where(public.describe_exception(exc, files=files)))
                    continue
                except BaseException as exc:  # noqa: B036 - a sys.exit inside a function is an answer too
                    line = {"ok": False, "error": public.describe_exception(exc, files=files)}
                send("answer", case=inst["id"], call=call, **line)
        audit.active = False
        send("done", refused=guard.refused[:20], blocked=audit.refused[:20], events=dict(audit.events))
    except BaseException as exc:  # noqa: B036 - report, then end the process
        # For the student: what failed, in one line; for the instructor: the whole traceback.
        import traceback

        try:
            summary = f"{type(exc).__name__}: {exc}"[:600]
        except BaseException:  # noqa: B036 - an exception whose str() fails
            summary = type(exc).__name__
        send("fatal", stage=stage, error=summary, trace="".join(traceback.format_exception(exc))[-4000:])
        os._exit(FATAL)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
