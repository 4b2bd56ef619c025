# %% [markdown]
# # Homework 1 — the Jacobians (11) of the pendulum
#
# Successive linearization (Sec. 2 of the paper) replaces the plant (1) by the LTV model (9)
# whose matrices are the Jacobians (11) of the *discrete* map at the linearization point.
# In this homework you compute them by hand for the pendulum of the first lesson,
#
# $$\dot\theta = \omega, \qquad
# \dot\omega = -\frac{g}{l}\sin\theta - \frac{c}{m l^2}\,\omega + \frac{\tau}{m l^2},$$
#
# with state $x = [\theta, \omega]$, input $u = [\tau]$ and parameters
# `params.g`, `params.length` ($l$), `params.mass` ($m$), `params.damping` ($c$).
#
# * (a) the continuous-time Jacobians $A_c = \partial f/\partial x$, $B_c = \partial f/\partial u$;
# * (b) the Jacobians of the forward-Euler map $F(x, u) = x + T_s f(x, u)$;
# * (c) the Jacobians of one classical Runge-Kutta step (the map the package uses), by the chain rule.
#
# **Rules.** Write the formulas yourself with numpy. The package modules that compute these
# matrices (`contractive_mpc.models`, `.discretization`, `.linearization`) cannot be imported
# while grading; the helpers imported below can. Keep the function names and signatures.
#
# **Checking.** Run the `check(...)` cells: they compare your answers with the reference on
# public instances. The grader also runs hidden checks on other random states, inputs,
# parameters and sampling periods, with the tolerance `atol = 1e-11`, `rtol = 1e-10`
# (exact formulas pass easily; finite differences do not).

# %%
import numpy as np

from contractive_mpc.grader.homework.handouts.pendulum_jacobians import PendulumParameters, pendulum_rhs, rk4_step
from contractive_mpc.grader.homework.public import check

params = PendulumParameters()
print(params)
print("f at rest, tau = 1:", pendulum_rhs(np.zeros(2), np.array([1.0]), params))
print("one RK4 step of 0.1 s:", rk4_step(np.zeros(2), np.array([1.0]), params, 0.1))

# %% [markdown]
# ## (a) Continuous-time Jacobians
#
# Return the pair `(A_c, B_c)` with `A_c` of shape `(2, 2)` and `B_c` of shape `(2, 1)`
# (one column per input), evaluated at the state `x` (the input enters linearly here, but
# keep `u` in the signature: in general the Jacobians depend on it).


# %%
def continuous_jacobians(x, u, params):
    """Return (A_c, B_c) = (df/dx, df/du) of the pendulum at (x, u)."""
    ### BEGIN SOLUTION
    theta = float(x[0])
    inertia = params.mass * params.length**2
    A_c = np.array([[0.0, 1.0],
                    [-params.g / params.length * np.cos(theta), -params.damping / inertia]])
    B_c = np.array([[0.0], [1.0 / inertia]])
    return A_c, B_c
    ### END SOLUTION


# %% [check]
check("pendulum_jacobians", part="a")

# %% [markdown]
# ## (b) Forward Euler
#
# The simplest discretization is $F(x, u) = x + T_s f(x, u)$. Return its Jacobians
# $\partial F/\partial x$ and $\partial F/\partial u$ at `(x, u)` for the sampling period `Ts`.
# Reuse your answer to (a).


# %%
def euler_jacobians(x, u, params, Ts):
    """Return (A, B) of the forward-Euler map x+ = x + Ts f(x, u)."""
    ### BEGIN SOLUTION
    A_c, B_c = continuous_jacobians(x, u, params)
    return np.eye(2) + Ts * A_c, Ts * B_c
    ### END SOLUTION


# %% [check]
check("pendulum_jacobians", part="b")

# %% [markdown]
# ## (c) One Runge-Kutta step, by the chain rule
#
# The package's discrete map is RK4 (docs/design.md, decision 6). With $h = T_s$ and $u$ held:
#
# $$k_1 = f(x), \; k_2 = f(x + \tfrac h2 k_1), \; k_3 = f(x + \tfrac h2 k_2), \; k_4 = f(x + h k_3),
# \qquad F = x + \tfrac h6 (k_1 + 2k_2 + 2k_3 + k_4).$$
#
# Differentiate it: for example
# $\partial k_2/\partial x = A_c(x + \tfrac h2 k_1)\,(I + \tfrac h2\,\partial k_1/\partial x)$ and
# $\partial k_2/\partial u = A_c(\cdot)\,\tfrac h2\,\partial k_1/\partial u + B_c$. `rk4_step(x, u, params, Ts)`
# is the map itself, if you want to compare with a finite difference while you work.


# %%
def rk4_jacobians(x, u, params, Ts):
    """Return (A, B) = (dF/dx, dF/du) of one RK4 step of length Ts."""
    ### BEGIN SOLUTION
    x = np.asarray(x, dtype=float)
    h = Ts
    I2 = np.eye(2)
    k1 = pendulum_rhs(x, u, params)
    A1, B1 = continuous_jacobians(x, u, params)
    x2 = x + h / 2 * k1
    k2 = pendulum_rhs(x2, u, params)
    A2, B2 = continuous_jacobians(x2, u, params)
    dk2_dx, dk2_du = A2 @ (I2 + h / 2 * A1), A2 @ (h / 2 * B1) + B2
    x3 = x + h / 2 * k2
    A3, B3 = continuous_jacobians(x3, u, params)
    dk3_dx, dk3_du = A3 @ (I2 + h / 2 * dk2_dx), A3 @ (h / 2 * dk2_du) + B3
    x4 = x + h * pendulum_rhs(x3, u, params)
    A4, B4 = continuous_jacobians(x4, u, params)
    dk4_dx, dk4_du = A4 @ (I2 + h * dk3_dx), A4 @ (h * dk3_du) + B4
    A = I2 + h / 6 * (A1 + 2 * dk2_dx + 2 * dk3_dx + dk4_dx)
    B = h / 6 * (B1 + 2 * dk2_du + 2 * dk3_du + dk4_du)
    return A, B
    ### END SOLUTION


# %% [check]
check("pendulum_jacobians")

# %% [markdown]
# ## Questions (not graded)
#
# 1. At the hanging rest position, how do the eigenvalues of $A_c$ and of the RK4 $A$ relate
#    (compare $e^{\lambda T_s}$ with the eigenvalues of $A$)?
# 2. Where does $A_c$ change sign, and what does that say about linearizing the upright pendulum?
#
# **Submit** this notebook (or a `.py` file with the three functions).
