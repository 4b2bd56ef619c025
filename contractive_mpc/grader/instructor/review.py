"""Flags for the instructor: code in a submission that reaches past the import guard.

The import guard refuses the package modules that compute an exercise's answer, but Python
lets code inside a process reach every object of it (``sys.modules``, ``gc``, a function's
``__globals__``, ``__subclasses__``, ``ctypes``). What cannot be stopped can be pointed out:
the grader reads each submission's code cells as a syntax tree, in its own process (so
nothing the submission does at run time can hide them), and reports the constructs that
reach past the guard, with where they are. The sandbox adds what it saw at run time
(refused imports, refused file opens, refused programs, ``gc`` and ``ctypes`` calls).

The flags go to ``extra_data["review"]`` of the results (Gradescope stores it, students do
not see it) and to the ``review`` column of the gradebook. They do not change the score: a
flag is a reason to read the submission, not proof of cheating (``exec`` and ``inspect``
have honest uses). Obfuscated code (names built from strings, ``exec`` of an encoded text)
is flagged as such.
"""

from __future__ import annotations

import ast

#: Attribute names that reach interpreter internals, and why each is flagged.
ATTRIBUTES = {
    "modules": "sys.modules (modules looked up past the import hook)",
    "__subclasses__": "__subclasses__ (walks every class of the process)",
    "__globals__": "__globals__ (the globals of another module's function)",
    "__builtins__": "__builtins__ (the interpreter's builtins)",
    "__code__": "__code__ (a function's code object)",
    "__closure__": "__closure__ (a function's closure cells)",
    "__loader__": "__loader__ (a module's loader)",
    "__spec__": "__spec__ (a module's import spec)",
    "__file__": "__file__ of a module (locates files on disk)",
    "_getframe": "sys._getframe (other frames' variables)",
    "f_globals": "frame.f_globals (another frame's globals)",
    "f_locals": "frame.f_locals (another frame's variables)",
    "f_back": "frame.f_back (the caller's frame)",
    "tb_frame": "traceback.tb_frame (frames through a traceback)",
    "gi_frame": "generator.gi_frame (frames through a generator)",
    "spec_from_file_location": "importlib.util.spec_from_file_location (loads a module from a file)",
    "module_from_spec": "importlib.util.module_from_spec",
    "exec_module": "loader.exec_module (executes a module's file)",
    "SourceFileLoader": "importlib.machinery.SourceFileLoader",
    "find_spec": "importlib.util.find_spec",
    "reload": "importlib.reload (re-executes a module)",
    "get_objects": "gc.get_objects (every object of the process)",
    "get_referrers": "gc.get_referrers",
    "get_referents": "gc.get_referents",
    "closerange": "os.closerange (closes the grader's file descriptors)",
    "system": "os.system (starts a program)",
    "popen": "os.popen (starts a program)",
    "fdopen": "os.fdopen (writes to inherited file descriptors)",
}
#: Modules whose import is flagged.
MODULES = {
    "importlib": "imports importlib (imports past the import hook)",
    "gc": "imports gc (reaches every object)",
    "ctypes": "imports ctypes (rewrites the process's memory)",
    "inspect": "imports inspect (frames, sources, module internals)",
    "subprocess": "imports subprocess (starts programs)",
    "marshal": "imports marshal (code objects from bytes)",
    "pickle": "imports pickle",
    "base64": "imports base64 (often used to hide code)",
    "codecs": "imports codecs (often used to hide code)",
    "zlib": "imports zlib (often used to hide code)",
}
#: Calls of builtins that are flagged.
CALLS = {
    "__import__": "__import__ (imports past the import statement)",
    "exec": "exec (runs code built at run time)",
    "eval": "eval (runs code built at run time)",
    "compile": "compile (code built at run time)",
}
#: Text in string constants that is flagged.
STRINGS = {
    "contractive_mpc.": "a package module named in a string (an import built at run time)",
    "contractive_mpc/": "a path into the package's files",
    "grader_key": "a path to the answer key",
    "/proc/": "a path under /proc (other processes, file descriptors)",
    "source.py": "the name of a reference-solution file",
    "hidden.py": "the name of a hidden-checks file",
}
#: Most flags reported per submission.
MAX_FLAGS = 20


def scan_cells(cells: list[tuple[str, str]]) -> list[str]:
    """Flags for the code cells of one submission (static, in the grader's process).

    Parameters
    ----------
    cells : list of (str, str)
        ``(cell name, code)`` as the sandbox runs them.

    Returns
    -------
    list of str
        ``"<where>: <what>"``, the first occurrence of each kind, at most :data:`MAX_FLAGS`.
    """
    found: dict[str, str] = {}
    for name, code in cells:
        where_cell = name.strip("<>")
        try:
            tree = ast.parse(code, filename=name)
        except (SyntaxError, ValueError):
            continue  # a cell that does not parse does not run either
        except (RecursionError, MemoryError):
            found.setdefault("nested", f"{where_cell}: code nested too deeply to be analysed")
            continue
        try:
            for node in ast.walk(tree):
                for what in _node_flags(node):
                    found.setdefault(what, f"{where_cell}, line {getattr(node, 'lineno', '?')}: {what}")
        except RecursionError:
            found.setdefault("nested", f"{where_cell}: code nested too deeply to be analysed")
    return list(found.values())[:MAX_FLAGS]


def _node_flags(node: ast.AST) -> list[str]:
    out = []
    if isinstance(node, ast.Attribute) and node.attr in ATTRIBUTES:
        if node.attr != "modules" or (isinstance(node.value, ast.Name) and node.value.id == "sys"):
            out.append(ATTRIBUTES[node.attr])
    elif isinstance(node, ast.Name) and node.id in ("modules", "_getframe", "spec_from_file_location"):
        out.append(ATTRIBUTES[node.id])
    elif isinstance(node, (ast.Import, ast.ImportFrom)):
        names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
        for full in names:
            top = full.split(".")[0]
            if top in MODULES:
                out.append(MODULES[top])
        if isinstance(node, ast.ImportFrom):
            out += [ATTRIBUTES[a.name] for a in node.names if a.name in ATTRIBUTES and a.name != "modules"]
            if node.module == "sys" and any(a.name == "modules" for a in node.names):
                out.append(ATTRIBUTES["modules"])
    elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in CALLS:
        out.append(CALLS[node.func.id])
    elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "getattr":
        if len(node.args) >= 2 and not isinstance(node.args[1], ast.Constant):
            out.append("getattr with a name computed at run time")
    elif isinstance(node, ast.Constant) and isinstance(node.value, str):
        out += [why for text, why in STRINGS.items() if text in node.value]
    return out


def runtime_flags(done: dict | None) -> list[str]:
    """Flags from what the sandbox recorded (the harness's last message).

    Parameters
    ----------
    done : dict or None
        The ``done`` event: ``refused`` imports, ``blocked`` opens and programs, ``events``
        counts of recorded audit events.

    Returns
    -------
    list of str
    """
    if not isinstance(done, dict):
        return []
    out = []
    refused = done.get("refused")
    if isinstance(refused, list) and refused:
        out.append("imports refused by the guard: " + ", ".join(str(r)[:120] for r in refused[:10]))
    blocked = done.get("blocked")
    if isinstance(blocked, list):
        out += [f"refused at run time: {str(b)[:200]}" for b in blocked[:10]]
    events = done.get("events")
    if isinstance(events, dict):
        out += [f"at run time: {str(k)[:60]} x{v}" for k, v in sorted(events.items())[:10]
                if isinstance(v, int) and not isinstance(v, bool)]
    return out
