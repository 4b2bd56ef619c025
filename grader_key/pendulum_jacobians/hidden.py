"""Hidden checks of homework 1 (grader side only)."""

from contractive_mpc.grader.homework.checks import Check, arrays_close
from contractive_mpc.grader.homework.handouts.pendulum_jacobians import TOL

#: Grader-side seed; the instances of a grading are drawn from it and the submission's digest.
SEED = 0x6A1E_0011
#: (kind, count) of the hidden instances.
INSTANCES = (("random", 8),)

CHECKS = (
    Check("(a) A_c = df/dx at random states and parameters", 2.0, "continuous_jacobians",
          arrays_close({"A": (2, 2)}, **TOL), hidden=True,
          hint="d/dtheta of -(g/l) sin(theta) is -(g/l) cos(theta); the damping term gives -c/(m l^2) in the "
               "omega column; theta' = omega gives the first row [0, 1]."),
    Check("(a) B_c = df/du for random parameters", 1.0, "continuous_jacobians", arrays_close({"B": (2, 1)}, **TOL),
          hidden=True, hint="the torque enters the omega equation divided by the inertia m l^2."),
    Check("(b) forward Euler: A = I + Ts A_c, B = Ts B_c", 1.5, "euler_jacobians",
          arrays_close({"A": (2, 2), "B": (2, 1)}, **TOL), hidden=True,
          hint="F(x, u) = x + Ts f(x, u): the identity comes from the x term."),
    Check("(c) RK4: A = dF/dx by the chain rule through k1 .. k4", 1.5, "rk4_jacobians",
          arrays_close({"A": (2, 2)}, **TOL), hidden=True,
          hint="each k_j is f at a point that moves with x: dk_j/dx = A_c(point_j) (I + c_j h dk_{j-1}/dx), "
               "with c_j = 1/2, 1/2, 1."),
    Check("(c) RK4: B = dF/du by the chain rule through k1 .. k4", 1.0, "rk4_jacobians",
          arrays_close({"B": (2, 1)}, **TOL), hidden=True,
          hint="u enters each k_j directly (B_c) and through the point it is evaluated at "
               "(A_c(point_j) c_j h dk_{j-1}/du)."),
)
