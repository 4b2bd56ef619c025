"""The plant interface every model implements.

A plant is continuous time, ``xdot = f(x, u, d)``, with state ``x`` (nx,), input ``u``
(nu,) and disturbance ``d`` (nd,). A subclass writes :meth:`Model.dynamics` once with
CasADi operations (``casadi.sin``, ``casadi.vertcat``, ...). The package then derives,
from that single expression, the numeric right-hand side, the discrete map of
:mod:`contractive_mpc.discretization` and its exact derivatives (eq. (11)); no algorithm
differentiates a model itself.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from functools import cached_property

import casadi as ca
import numpy as np

from ..errors import NonFinitePredictionError
from ..validation import all_finite, as_array


class Model(ABC):
    """Continuous-time plant ``xdot = f(x, u, d)``.

    Subclasses set the class attributes ``state_names``, ``input_names`` and
    ``disturbance_names`` and implement :meth:`dynamics`, :meth:`equilibrium_input`
    and the input bounds. Everything else is derived.
    """

    state_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()
    disturbance_names: tuple[str, ...] = ()

    @property
    def nx(self) -> int:
        """Number of states."""
        return len(self.state_names)

    @property
    def nu(self) -> int:
        """Number of inputs."""
        return len(self.input_names)

    @property
    def nd(self) -> int:
        """Number of disturbance channels."""
        return len(self.disturbance_names)

    @abstractmethod
    def dynamics(self, x, u, d):
        """Right-hand side of ``xdot = f(x, u, d)`` written with CasADi operations.

        Parameters
        ----------
        x, u, d : casadi.SX
            Column vectors of sizes nx, nu, nd.

        Returns
        -------
        casadi.SX
            Column vector of size nx.
        """

    @abstractmethod
    def equilibrium_input(self) -> np.ndarray:
        """Input that holds the plant at rest with zero disturbance (hover for a quadcopter)."""

    def equilibrium_state(self) -> np.ndarray:
        """State of the equilibrium held by :meth:`equilibrium_input` (the origin by default)."""
        return np.zeros(self.nx)

    def equilibrium_near(self, x: np.ndarray) -> np.ndarray:
        """The equilibrium state whose linearization stands for ``x`` in the terminal weight.

        A plant with a family of equilibria (the quadcopter hovers at any position and
        heading) returns the member closest to ``x``; the default is the single
        :meth:`equilibrium_state`. Controllers cache one terminal weight per returned
        state, so a subclass should return a few distinct (e.g. rounded) values.

        Parameters
        ----------
        x : numpy.ndarray, shape (nx,)
            The state (typically the last predicted state of a horizon).

        Returns
        -------
        numpy.ndarray, shape (nx,)
            An equilibrium state.

        Raises
        ------
        InvalidInputError
            If ``x`` is not an (nx,) array of real numbers.
        NonFinitePredictionError
            If ``x`` contains NaN or inf (a prediction that diverged).
        """
        self._check_state_for_equilibrium(x)
        return self.equilibrium_state()

    def _check_state_for_equilibrium(self, x) -> np.ndarray:
        """``x`` as an (nx,) float array; NonFinitePredictionError when it is NaN/inf, InvalidInputError else."""
        if type(x) is np.ndarray and x.dtype == np.float64 and x.shape == (self.nx,):  # a prediction's terminal state
            if not all_finite(x):
                raise NonFinitePredictionError("x: the state is not finite (NaN or inf): the prediction diverged, "
                                               "no equilibrium stands for it")
            return x
        try:
            arr = np.asarray(x)
        except (TypeError, ValueError):
            arr = None
        if arr is not None and arr.dtype.kind in "iuf" and arr.shape == (self.nx,) and not np.all(np.isfinite(arr)):
            raise NonFinitePredictionError("x: the state is not finite (NaN or inf): the prediction diverged, "
                                           "no equilibrium stands for it")
        return as_array("x", x, (self.nx,))

    @property
    @abstractmethod
    def state_envelope(self) -> tuple[np.ndarray, np.ndarray]:
        """Box of states the plant is expected to stay in, ``(lower, upper)``.

        The Taylor remainder bound of (20) takes its Hessian supremum over this box.
        """

    @property
    def envelope_states(self) -> np.ndarray:
        """Mask of the states whose range matters for the linearization (the controllers warn outside it).

        All by default; a model whose ``f`` does not depend on some states, or only
        periodically, leaves them out (their range does not change the Hessian supremum).
        """
        return np.ones(self.nx, dtype=bool)

    @property
    @abstractmethod
    def input_lower(self) -> np.ndarray:
        """Lower input bounds, the set U of (5)."""

    @property
    @abstractmethod
    def input_upper(self) -> np.ndarray:
        """Upper input bounds, the set U of (5)."""

    @cached_property
    def symbols(self) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        """Symbolic ``(x, u, d, f(x, u, d))``, built once."""
        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u", self.nu)
        d = ca.SX.sym("d", self.nd)
        xdot = self.dynamics(x, u, d)
        if xdot.shape != (self.nx, 1):
            raise TypeError(f"{type(self).__name__}.dynamics must return a ({self.nx}, 1) vector, got {xdot.shape}")
        return x, u, d, xdot

    @cached_property
    def _f_function(self) -> ca.Function:
        x, u, d, xdot = self.symbols
        return ca.Function("f", [x, u, d], [xdot])

    def f(self, x, u, d=None) -> np.ndarray:
        """Evaluate the continuous-time derivative ``xdot = f(x, u, d)``.

        Parameters
        ----------
        x : array_like, shape (nx,)
            State.
        u : array_like, shape (nu,)
            Input.
        d : array_like, shape (nd,), optional
            Disturbance; zero when omitted.

        Returns
        -------
        numpy.ndarray, shape (nx,)
        """
        x = as_array("x", x, (self.nx,))
        u = as_array("u", u, (self.nu,))
        d = np.zeros(self.nd) if d is None else as_array("d", d, (self.nd,))
        return np.asarray(self._f_function(x, u, d)).reshape(self.nx)
