"""The closed loop of Algorithm 1: run a controller against the plant and log every step.

At each sampling instant ``k`` (time ``t_k = k Ts``) :func:`simulate` does what the steps
of Algorithm 1 (NMPC Algorithm) ask of the world outside the controller:

1. read the reference over the horizon, ``x^r_{k+i}``, ``i = 0, ..., N`` and
   ``u^r_{k+i}``, ``i = 0, ..., N - 1``, from the scenario;
2. estimate the disturbance ``d_{k+i}``, ``i = 0, ..., N - 1`` (Step 1). By default this
   is footnote 1 of the paper: when the future disturbance is not available,
   ``d_{k+i} = d_{k+i-1}``, i.e. the last measured wind is held over the horizon;
3. call the controller (Steps 1-4 live inside ``controller.solve``);
4. apply the first move ``u*_{k|k}`` to the plant (Step 5) with the *true* disturbance
   of the scenario, and move the horizon forward (Step 6).

Every array of the log is time-major: row ``k`` belongs to instant ``k``. The state log
has one row more than the others, ``x[0] = x0`` and ``x[k + 1] = F(x[k], u[k], wind[k])``.

A run that fails part-way (the controller raises, the plant blows up to NaN) keeps the
steps already logged: see the ``raise_errors`` argument of :func:`simulate`.

Lost flights
------------
A run is *lost* from the first instant at which its position error (the distance to the
reference position, :attr:`SimulationResult.position_error`) exceeds
:data:`LOST_POSITION_ERROR`, 1.5 m, or when its state blew up to NaN/inf. The bound is four
times the largest error of the paper's 1 N flights (0.40 m, plain and iterated NMPC at N = 3,
three seeds of both maneuvers) and three radii of the 0.5 m landing pad of the comparison's
success criterion; at 4 N most flights pass it (measured: 2.2-5.9 m) while every step still
reports ``optimal``. (For plants with fewer than three states, the pendulum, only a blow-up
counts.) A lost run is a flag, not an error: :func:`simulate` returns it whole
and emits a :class:`~contractive_mpc.errors.LostFlightWarning`;
:meth:`SimulationResult.summary` and the comparison count it.
"""

from __future__ import annotations

import os
import warnings
import zipfile
from collections import Counter
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from .errors import InvalidInputError, LostFlightWarning
from .io import atomic_savez
from .validation import as_array, flag, positive_float, positive_int
from .validation import seed as check_seed

__all__ = ["LOST_POSITION_ERROR", "WIND_ESTIMATES", "SimulationResult", "simulate"]

#: Position error (m) beyond which a flight counts as lost (module docstring, "Lost flights").
LOST_POSITION_ERROR = 1.5

#: Accepted values of the ``wind_estimate`` argument of :func:`simulate`.
WIND_ESTIMATES = ("previous", "none", "perfect")

_FORMAT_VERSION = 1

# Array fields of SimulationResult, in order, and the metadata fields saved as 0-d arrays.
_ARRAY_FIELDS = (
    "t", "x", "u", "x_ref", "u_ref", "wind", "J", "J0", "J_delta", "J0_delta",
    "iterations", "status", "fallback", "solve_time", "active",
)  # fmt: skip
_OPTIONAL_ARRAY_FIELDS = ("tube_lower", "tube_upper")
# String fields a log of an older version may lack; read back as "" when missing.
_OPTIONAL_STR_FIELDS = ("solve_path", "solved_by")
_STR_META = ("controller", "scenario", "error", "wind_estimate")


@dataclass(eq=False)
class SimulationResult:
    """Log of one closed-loop run, time-major, ``K`` completed steps.

    Attributes
    ----------
    t : numpy.ndarray, shape (K,)
        Sampling instants ``t_k = k Ts`` in seconds.
    x : numpy.ndarray, shape (K + 1, nx)
        Plant states; ``x[0]`` is the initial state and ``x[k + 1]`` the state reached
        after applying ``u[k]`` under ``wind[k]``.
    u : numpy.ndarray, shape (K, nu)
        Inputs applied to the plant, ``u*_{k|k}``.
    x_ref : numpy.ndarray, shape (K, nx)
        Reference state at ``t_k`` (first row of the horizon reference).
    u_ref : numpy.ndarray, shape (K, nu)
        Reference input at ``t_k``.
    wind : numpy.ndarray, shape (K, nd)
        True disturbance acting on the plant over ``[t_k, t_{k+1})``.
    J, J0, J_delta, J0_delta : numpy.ndarray, shape (K,)
        Costs reported by the controller (see :class:`~contractive_mpc.algorithms.result.SolveResult`).
    iterations : numpy.ndarray of int, shape (K,)
        Linearize-and-solve passes per step.
    status : numpy.ndarray of str, shape (K,)
        Solver status per step.
    fallback : numpy.ndarray of bool, shape (K,)
        True where the controller applied its warm start (Remark 3).
    solve_time : numpy.ndarray, shape (K,)
        Wall time of each control step in seconds, as measured by the controller.
    active : numpy.ndarray of str, shape (K,)
        Labels of the active constraints joined with ``","``; ``""`` when none.
    solve_path : numpy.ndarray of str, shape (K,)
        How each step was solved (``SolveResult.path``): ``"qp"`` when the problem without its
        cone constraints settled every solve of the step, ``"socp"`` when the cone solver was
        needed; ``""`` for a controller that does not say (the IPOPT baseline).
    solved_by : numpy.ndarray of str, shape (K,)
        The solver that settled each step (``SolveResult.solver``, e.g. ``"DAQP"`` on the QP
        path, ``"CLARABEL"`` on the cone path); ``""`` for a controller that does not say.
    controller : str
        Name of the controller.
    horizon : int
        Its prediction horizon ``N``.
    scenario : str
        Name of the scenario.
    seed : int or None
        Seed of the scenario's random wind, when it has one.
    Ts : float
        Sampling period in seconds.
    error : str
        ``""`` when the run completed, else ``"Step<k>: <ExceptionType>: <message>"``
        for the step ``k`` that failed (the log then holds the ``k`` steps before it).
    wind_estimate : str
        The disturbance estimate the controller was given (see :func:`simulate`).
    tube_lower, tube_upper : numpy.ndarray or None, shape (K, N + 1, nx)
        Predicted bounding tube of each step, NaN at steps whose controller gave none;
        ``None`` when no step had one.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    x_ref: np.ndarray
    u_ref: np.ndarray
    wind: np.ndarray
    J: np.ndarray
    J0: np.ndarray
    J_delta: np.ndarray
    J0_delta: np.ndarray
    iterations: np.ndarray
    status: np.ndarray
    fallback: np.ndarray
    solve_time: np.ndarray
    active: np.ndarray
    controller: str
    horizon: int
    scenario: str
    seed: int | None
    Ts: float
    error: str = ""
    wind_estimate: str = "previous"
    tube_lower: np.ndarray | None = None
    tube_upper: np.ndarray | None = None
    solve_path: np.ndarray | None = None
    solved_by: np.ndarray | None = None

    def __post_init__(self):
        # A log without them (an older file, a hand-made result): nothing is known.
        if self.solve_path is None:
            self.solve_path = np.full(self.t.shape[0], "", dtype=str)
        if self.solved_by is None:
            self.solved_by = np.full(self.t.shape[0], "", dtype=str)

    # ------------------------------------------------------------------ derived values
    @property
    def n_steps(self) -> int:
        """Number of completed steps ``K``."""
        return int(self.t.shape[0])

    @property
    def completed(self) -> bool:
        """True when the run ended without an error."""
        return self.error == ""

    @property
    def fallback_count(self) -> int:
        """Number of steps at which the controller fell back to its warm start."""
        return int(np.count_nonzero(self.fallback))

    @property
    def fallback_reasons(self) -> dict[str, int]:
        """Solver status -> number of fallback steps that ended with it."""
        return dict(sorted(Counter(str(s) for s in self.status[self.fallback]).items()))

    @property
    def lost_step(self) -> int | None:
        """First instant ``k`` at which the flight was lost, or ``None`` (module docstring, "Lost flights").

        The first ``k`` with ``position_error[k] > LOST_POSITION_ERROR``; ``K`` when no logged
        instant exceeds it but the final state ``x[K]`` is NaN or inf (the run blew up). The
        distance applies to plants whose first three states are a position (``nx >= 3``, the
        quadcopter); a smaller plant (the pendulum, whose "position error" mixes an angle and
        a rate) is lost only when it blows up.
        """
        if self.x.shape[1] >= 3:
            beyond = np.flatnonzero(self.position_error > LOST_POSITION_ERROR)
            if beyond.size:
                return int(beyond[0])
        if not np.all(np.isfinite(self.x[-1])):
            return self.n_steps
        return None

    @property
    def lost(self) -> bool:
        """True when the flight was lost (:attr:`lost_step` is not None)."""
        return self.lost_step is not None

    @property
    def position_error(self) -> np.ndarray:
        """Tracking error of the position, shape (K,).

        The Euclidean distance between ``x[k, :3]`` and ``x_ref[k, :3]`` for
        ``k = 0, ..., K - 1`` (the final state ``x[K]`` has no logged reference). The
        first three states are the position ``(n, e, h)`` of the quadcopter; for a plant
        with fewer states all of them are used (the pendulum's whole state).
        """
        p = min(3, self.x.shape[1])
        K = self.n_steps
        return np.linalg.norm(self.x[:K, :p] - self.x_ref[:, :p], axis=1)

    @property
    def active_counts(self) -> dict[str, int]:
        """Label -> number of steps at which that group of constraints was active (yours included)."""
        counts = Counter(label for entry in self.active for label in str(entry).split(",") if label)
        return dict(sorted(counts.items()))

    def summary(self) -> dict[str, float | int]:
        """Scalar figures of the run.

        Returns
        -------
        dict
            ``n_steps``; ``rms_position_error`` and ``max_position_error`` (see
            :attr:`position_error`); ``fallback_count``; ``solve_time_median``,
            ``solve_time_p95`` and ``solve_time_max`` in seconds; ``mean_iterations``;
            ``active_15_count`` and ``active_21_count``, the number of steps at which a
            constraint whose label contains ``"(15)"`` (contraction) or ``"(21)"``
            (worst-case contraction) was active; ``active[<label>]``, the same for every label
            that was active (:attr:`active_counts`); ``qp_share``, the share of steps settled by the QP-first
            screening (NaN when the controller does not say); ``solved_by[<SOLVER>]``, the number of steps
            each solver settled (:attr:`solved_by`; a swap of solvers shows here); ``lost``, 1 when the flight
            was lost and 0 otherwise (:attr:`lost_step` says when). Statistics of an empty log are NaN.
        """
        K = self.n_steps
        err = self.position_error

        def stat(fn, values) -> float:
            return float(fn(values)) if K else float("nan")

        return {
            "n_steps": K,
            "rms_position_error": stat(lambda e: np.sqrt(np.mean(e**2)), err),
            "max_position_error": stat(np.max, err),
            "fallback_count": self.fallback_count,
            "solve_time_median": stat(np.median, self.solve_time),
            "solve_time_p95": stat(lambda s: np.percentile(s, 95), self.solve_time),
            "solve_time_max": stat(np.max, self.solve_time),
            "mean_iterations": stat(np.mean, self.iterations),
            "active_15_count": int(sum("(15)" in a for a in self.active)),
            "active_21_count": int(sum("(21)" in a for a in self.active)),
            **{f"active[{label}]": n for label, n in self.active_counts.items()},
            "qp_share": stat(np.mean, self.solve_path == "qp") if np.any(self.solve_path != "") else float("nan"),
            **{f"solved_by[{name}]": n for name, n in sorted(Counter(s for s in self.solved_by if s).items())},
            "lost": int(self.lost),
        }

    # ------------------------------------------------------------------ persistence
    def save(self, path) -> Path:
        """Write the log to a compressed ``.npz`` file (no pickled objects), atomically.

        The file is written next to its target and moved onto it (:mod:`contractive_mpc.io`):
        a reader never sees a half-written log.

        Parameters
        ----------
        path : str or os.PathLike
            Target file; ``".npz"`` is appended when missing. Its folder must exist.

        Returns
        -------
        pathlib.Path
            The file written.

        Raises
        ------
        InvalidInputError
            If ``path`` is not a path, or the file cannot be written there.
        """
        if not isinstance(path, (str, os.PathLike)):
            raise InvalidInputError(f"path: expected a file name (str or os.PathLike), got {type(path).__name__}")
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        data: dict[str, np.ndarray] = {"format_version": np.array(_FORMAT_VERSION)}
        for name in _ARRAY_FIELDS:
            value = getattr(self, name)
            data[name] = np.asarray(value, dtype=str) if name in ("status", "active") else np.asarray(value)
        for name in _OPTIONAL_ARRAY_FIELDS:
            if getattr(self, name) is not None:
                data[name] = np.asarray(getattr(self, name))
        for name in _OPTIONAL_STR_FIELDS:
            data[name] = np.asarray(getattr(self, name), dtype=str)
        for name in _STR_META:
            data[name] = np.array(str(getattr(self, name)))
        data["horizon"] = np.array(int(self.horizon))
        data["Ts"] = np.array(float(self.Ts))
        if self.seed is not None:
            data["seed"] = np.array(check_seed("seed", self.seed), dtype=np.int64)
        try:
            atomic_savez(path, **data)
        except OSError as exc:
            raise InvalidInputError(f"path: cannot write {path}: {exc.strerror or exc}") from exc
        return path

    @classmethod
    def load(cls, path) -> SimulationResult:
        """Read a log written by :meth:`save`.

        Parameters
        ----------
        path : str or os.PathLike
            The ``.npz`` file (the suffix may be omitted).

        Returns
        -------
        SimulationResult

        Raises
        ------
        FileNotFoundError
            If there is no such file.
        InvalidInputError
            If ``path`` is not a path, or the file is not a log written by :meth:`save`.
        """
        if not isinstance(path, (str, os.PathLike)):
            raise InvalidInputError(f"path: expected a file name (str or os.PathLike), got {type(path).__name__}")
        path = Path(path)
        if not path.exists() and path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        try:
            npz = np.load(path, allow_pickle=False)
        except FileNotFoundError:
            raise
        except (OSError, ValueError, zipfile.BadZipFile) as exc:
            raise InvalidInputError(f"path: {path} is not a SimulationResult file ({exc})") from exc
        if not isinstance(npz, np.lib.npyio.NpzFile):
            raise InvalidInputError(f"path: {path} is not a SimulationResult file (a single array, not an .npz)")
        with npz:
            missing = [n for n in (*_ARRAY_FIELDS, *_STR_META, "horizon", "Ts") if n not in npz.files]
            if missing:
                raise InvalidInputError(f"{path}: not a SimulationResult file, missing {', '.join(missing)}")
            kwargs = {name: npz[name] for name in _ARRAY_FIELDS}
            kwargs.update({name: (npz[name] if name in npz.files else None) for name in _OPTIONAL_ARRAY_FIELDS})
            kwargs.update({name: (npz[name] if name in npz.files else None) for name in _OPTIONAL_STR_FIELDS})
            kwargs.update({name: str(npz[name][()]) for name in _STR_META})
            kwargs["horizon"] = int(npz["horizon"][()])
            kwargs["Ts"] = float(npz["Ts"][()])
            kwargs["seed"] = int(npz["seed"][()]) if "seed" in npz.files else None
        return cls(**kwargs)

    def __eq__(self, other) -> bool:
        """Field-by-field equality; arrays compare element-wise with NaN equal to NaN."""
        if not isinstance(other, SimulationResult):
            return NotImplemented
        for f in fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                if a is None or b is None:
                    return False
                a, b = np.asarray(a), np.asarray(b)
                if a.shape != b.shape or a.dtype.kind != b.dtype.kind:
                    return False
                if not np.array_equal(a, b, equal_nan=a.dtype.kind == "f"):
                    return False
            elif a != b:
                return False
        return True

    __hash__ = None  # mutable and array-valued


class _Log:
    """Preallocated arrays filled step by step, truncated to the completed steps at the end."""

    def __init__(self, K: int, N: int, nx: int, nu: int, nd: int, x0: np.ndarray):
        self.K, self.N, self.nx = K, N, nx
        self.t = np.zeros(K)
        self.x = np.full((K + 1, nx), np.nan)
        self.x[0] = x0
        self.u = np.full((K, nu), np.nan)
        self.x_ref = np.full((K, nx), np.nan)
        self.u_ref = np.full((K, nu), np.nan)
        self.wind = np.zeros((K, nd))
        self.J = np.full(K, np.nan)
        self.J0 = np.full(K, np.nan)
        self.J_delta = np.full(K, np.nan)
        self.J0_delta = np.full(K, np.nan)
        self.iterations = np.zeros(K, dtype=int)
        self.status: list[str] = []
        self.fallback = np.zeros(K, dtype=bool)
        self.solve_time = np.full(K, np.nan)
        self.active: list[str] = []
        self.solve_path: list[str] = []
        self.solved_by: list[str] = []
        self.tube_lower: np.ndarray | None = None
        self.tube_upper: np.ndarray | None = None
        self.done = 0  # completed steps

    def store_tube(self, k: int, lower, upper) -> None:
        if lower is None or upper is None:
            return
        if self.tube_lower is None:
            shape = (self.K, self.N + 1, self.nx)
            self.tube_lower, self.tube_upper = np.full(shape, np.nan), np.full(shape, np.nan)
        self.tube_lower[k] = as_array("SolveResult.tube_lower", lower, (self.N + 1, self.nx))
        self.tube_upper[k] = as_array("SolveResult.tube_upper", upper, (self.N + 1, self.nx))

    def result(self, **meta) -> SimulationResult:
        n = self.done
        tubes = {}
        for name in _OPTIONAL_ARRAY_FIELDS:
            arr = getattr(self, name)
            tubes[name] = None if arr is None else arr[:n].copy()
        return SimulationResult(
            t=self.t[:n].copy(),
            x=self.x[: n + 1].copy(),
            u=self.u[:n].copy(),
            x_ref=self.x_ref[:n].copy(),
            u_ref=self.u_ref[:n].copy(),
            wind=self.wind[:n].copy(),
            J=self.J[:n].copy(),
            J0=self.J0[:n].copy(),
            J_delta=self.J_delta[:n].copy(),
            J0_delta=self.J0_delta[:n].copy(),
            iterations=self.iterations[:n].copy(),
            status=np.array(self.status[:n], dtype=str),
            fallback=self.fallback[:n].copy(),
            solve_time=self.solve_time[:n].copy(),
            active=np.array(self.active[:n], dtype=str),
            solve_path=np.array(self.solve_path[:n], dtype=str),
            solved_by=np.array(self.solved_by[:n], dtype=str),
            **tubes,
            **meta,
        )


def _disturbance_estimate(mode: str, wind: np.ndarray, k: int, N: int, nd: int) -> np.ndarray:
    """The ``(N, nd)`` disturbance forecast handed to the controller at step ``k``."""
    if mode == "none" or (mode == "previous" and k == 0):
        return np.zeros((N, nd))
    if mode == "previous":
        # Footnote 1: d_{k+i} = d_{k+i-1}, starting from the last measured d_{k-1}.
        return np.tile(wind[k - 1], (N, 1))
    idx = np.minimum(k + np.arange(N), wind.shape[0] - 1)  # "perfect", clamped at the end
    return wind[idx].copy()


def simulate(
    controller,
    scenario,
    *,
    plant=None,
    n_steps: int | None = None,
    progress: bool = False,
    wind_estimate: str = "previous",
    raise_errors: bool = False,
) -> SimulationResult:
    """Run the receding-horizon loop of Algorithm 1 on a scenario.

    Parameters
    ----------
    controller : Controller
        Anything following :class:`~contractive_mpc.algorithms.result.Controller`:
        ``model``, ``horizon``, ``name``, ``reset()`` and ``solve(x, x_ref, u_ref, d)``.
        ``reset()`` is called once, before the first step.
    scenario : Scenario
        Only ``Ts``, ``x0`` (nx,), ``wind`` (n_steps, nd), ``n_steps`` and
        ``reference(t) -> (x_ref (len(t), nx), u_ref (len(t), nu))`` are used, plus the
        optional ``name`` and ``seed`` for the log.
    plant : DiscreteModel, optional
        The map the loop is closed on, ``plant.step(x, u, d)``; the controller's own
        ``model`` by default. Pass another one to study model mismatch.
    n_steps : int, optional
        Number of steps to run, at most ``scenario.n_steps`` (all of them by default).
    progress : bool, optional
        Show a ``tqdm`` progress bar.
    wind_estimate : {"previous", "none", "perfect"}, optional
        The disturbance over the horizon given to the controller at step ``k``.
        ``"previous"`` (footnote 1, ``d_{k+i} = d_{k+i-1}``): the wind measured over the
        previous period, ``wind[k - 1]``, held over the horizon, zero at ``k = 0``.
        ``"none"``: zeros (Assumption 3). ``"perfect"``: the true future realisation
        ``wind[k + i]``, the last row repeated past the end of the scenario.
    raise_errors : bool, optional
        What to do when a step fails (any ``Exception`` from the reference, the
        controller or the plant, or an :class:`InvalidInputError` because the state or
        the reference is NaN/inf -- checked *before* the controller is called). When
        False (default) the log is truncated to the completed steps, ``error`` is set to
        ``"Step<k>: <ExceptionType>: <message>"``, a :class:`RuntimeWarning` is emitted
        and the partial result is returned. When True the exception is re-raised at
        once, with the partial result attached as its attribute ``partial_result``.

    Returns
    -------
    SimulationResult
        The log, ``K = n_steps`` steps when the run completed. A lost flight (module
        docstring, "Lost flights") is returned whole, with a
        :class:`~contractive_mpc.errors.LostFlightWarning`.

    Raises
    ------
    InvalidInputError
        Before the first step, when the arguments are inconsistent: unknown
        ``wind_estimate``, flags that are not bools, a controller or a scenario that lacks
        its protocol, a scenario seed a log cannot store (outside ``[0, 2**63)``), a scenario whose ``Ts``
        differs from the plant's or the controller model's, wrong shapes of ``x0`` or
        ``wind``, or ``n_steps`` beyond the scenario. During the run only when
        ``raise_errors`` is True.

    Notes
    -----
    The first state of the log is ``x0``; a state that became NaN is kept in the log
    (``x[K]``) so that the blow-up can be inspected.
    """
    if not isinstance(wind_estimate, str) or wind_estimate not in WIND_ESTIMATES:
        raise InvalidInputError(f"wind_estimate: expected one of {WIND_ESTIMATES}, got {wind_estimate!r}")
    progress = flag("progress", progress)
    raise_errors = flag("raise_errors", raise_errors)
    for attr in ("model", "horizon", "solve", "reset"):
        if not hasattr(controller, attr):
            raise InvalidInputError(f"controller: expected a Controller with '{attr}', got {type(controller).__name__}")
    for attr in ("Ts", "x0", "wind", "n_steps", "reference"):
        if not hasattr(scenario, attr):
            raise InvalidInputError(f"scenario: expected a Scenario (Ts, x0, wind, n_steps and reference(t)), "
                                    f"got {type(scenario).__name__} without '{attr}'")
    if not callable(scenario.reference):
        raise InvalidInputError("scenario.reference: expected a method reference(t) -> (x_ref, u_ref)")
    plant = controller.model if plant is None else plant
    for attr in ("step", "Ts", "nx", "nu", "nd"):
        if not hasattr(plant, attr):
            raise InvalidInputError(f"plant: expected a DiscreteModel with '{attr}', got {type(plant).__name__}")
    Ts = positive_float("scenario.Ts", scenario.Ts)
    for who, model in (("plant", plant), ("controller.model", controller.model)):
        if not np.isclose(Ts, float(model.Ts), rtol=1e-9, atol=0.0):
            raise InvalidInputError(f"scenario.Ts = {Ts} s differs from {who}.Ts = {model.Ts} s")
    N = positive_int("controller.horizon", controller.horizon)
    nx, nu, nd = plant.nx, plant.nu, plant.nd
    x0 = as_array("scenario.x0", scenario.x0, (nx,))
    wind = as_array("scenario.wind", scenario.wind, (None, nd))
    available = min(positive_int("scenario.n_steps", scenario.n_steps), wind.shape[0])
    K = available if n_steps is None else positive_int("n_steps", n_steps)
    if K > available:
        raise InvalidInputError(f"n_steps: the scenario has {available} steps, got {K}")
    seed = getattr(scenario, "seed", None)

    name = str(getattr(controller, "name", type(controller).__name__))
    meta = {
        "controller": name,
        "horizon": N,
        "scenario": str(getattr(scenario, "name", type(scenario).__name__)),
        "seed": None if seed is None else check_seed("scenario.seed", seed),
        "Ts": float(plant.Ts),
        "wind_estimate": wind_estimate,
    }
    log = _Log(K, N, nx, nu, nd, x0)
    steps = range(K)
    if progress:
        from tqdm.auto import tqdm

        steps = tqdm(steps, desc=f"{name} / {meta['scenario']}", unit="step")

    controller.reset()
    k = 0
    try:
        for k in steps:
            t_k = k * Ts
            x = log.x[k]
            if not np.all(np.isfinite(x)):
                raise InvalidInputError(f"plant state at t = {t_k:g} s contains NaN or inf (the closed loop blew up)")
            x_ref_h, u_ref_h = scenario.reference(t_k + Ts * np.arange(N + 1))
            x_ref_h = as_array("scenario.reference x_ref", x_ref_h, (N + 1, nx))
            u_ref_h = as_array("scenario.reference u_ref", u_ref_h, (N + 1, nu))[:N]
            d_hat = _disturbance_estimate(wind_estimate, wind, k, N, nd)

            res = controller.solve(x.copy(), x_ref_h, u_ref_h, d_hat)

            u_seq = as_array("SolveResult.u", res.u, (None, nu))
            if u_seq.shape[0] < 1:
                raise InvalidInputError("SolveResult.u: expected at least one input")
            u0 = u_seq[0]
            log.x[k + 1] = plant.step(x, u0, wind[k])
            log.t[k] = t_k
            log.u[k] = u0
            log.x_ref[k] = x_ref_h[0]
            log.u_ref[k] = u_ref_h[0]
            log.wind[k] = wind[k]
            log.J[k], log.J0[k] = float(res.J), float(res.J0)
            log.J_delta[k] = float(getattr(res, "J_delta", np.nan))
            log.J0_delta[k] = float(getattr(res, "J0_delta", np.nan))
            log.iterations[k] = int(getattr(res, "iterations", 1))
            log.status.append(str(res.status))
            log.fallback[k] = bool(getattr(res, "fallback", False))
            log.solve_time[k] = float(res.solve_time)
            log.active.append(",".join(str(a) for a in getattr(res, "active", ())))
            log.solve_path.append(str(getattr(res, "path", "")))
            log.solved_by.append(str(getattr(res, "solver", "")))
            log.store_tube(k, getattr(res, "tube_lower", None), getattr(res, "tube_upper", None))
            log.done = k + 1
        k = K
        if not np.all(np.isfinite(log.x[K])):
            raise InvalidInputError(f"plant state at t = {K * Ts:g} s contains NaN or inf (the closed loop blew up)")
    except Exception as exc:
        # Drop the half-written step: lists may hold one entry more than log.done.
        del log.status[log.done :], log.active[log.done :], log.solve_path[log.done :], log.solved_by[log.done :]
        partial = log.result(error=f"Step{k}: {type(exc).__name__}: {exc}", **meta)
        if raise_errors:
            try:
                exc.partial_result = partial
            except AttributeError:  # exceptions that refuse new attributes
                pass
            raise
        warnings.warn(f"simulation of {name} stopped early: {partial.error}", RuntimeWarning, stacklevel=2)
        _warn_if_lost(partial)
        return partial
    finally:
        if progress:
            steps.close()
    result = log.result(**meta)
    _warn_if_lost(result)
    return result


def _warn_if_lost(result: SimulationResult) -> None:
    k = result.lost_step
    if k is None:
        return
    err = result.position_error
    what = (f"position error {err[k]:.2f} m > LOST_POSITION_ERROR = {LOST_POSITION_ERROR:g} m" if k < err.size
            else "the state blew up to NaN or inf")
    warnings.warn(LostFlightWarning(f"{result.controller} (N = {result.horizon}) on {result.scenario}: flight lost at "
                                    f"t = {k * result.Ts:g} s: {what}"), stacklevel=3)
