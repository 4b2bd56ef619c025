# %% [markdown]
# # Homework 2 — the warm start (16) and its cost $J_0(k)$
#
# The contractive constraint (15), $J(k) \le J_0(k)$, bounds the cost of the new decision by
# the cost of the *initial solution* (16): the previous optimal sequence shifted by one move,
#
# $$\mathbf u^0_k = [u^*_{k|k-1}, \dots, u^*_{k+N-2|k-1}, \; 0]^T .$$
#
# The last move, "0" in the paper's deviation variables, is the reference input: the package
# appends the last reference input `u_ref[-1]` (hover for the quadcopter). At the first
# instant there is no previous solution and $\mathbf u^0$ is the reference input itself.
# $J_0(k)$ is the cost (12) of the prediction of the plant under $\mathbf u^0$:
#
# $$J = \sum_{i=0}^{N-1} \big[\tilde x_i^T Q \tilde x_i + \tilde u_i^T R \tilde u_i\big]
# + \tilde x_N^T P \tilde x_N, \qquad \tilde x = x - x_{ref}, \; \tilde u = u - u_{ref}.$$
#
# Arrays are time-major: `x` has shape `(N + 1, nx)`, `u` has shape `(N, nu)`.
#
# **Rules.** `contractive_mpc.cost` and the controllers compute these and cannot be imported
# while grading; `pendulum_step` below can. The hidden checks use other horizons, other
# state and input sizes (for (a) and (b)), and instances where only some terms of (12) are
# non-zero, with tolerances `rtol = 1e-9`, `atol = 1e-9`.

# %%
import numpy as np

from contractive_mpc.grader.homework.handouts.warm_start_cost import pendulum_step
from contractive_mpc.grader.homework.public import check

print(pendulum_step(np.array([0.5, 0.0]), np.array([0.0])))

# %% [markdown]
# ## (a) The shifted sequence (16)
#
# `u_prev` is the previous optimal sequence $\mathbf u^*_{k-1}$, shape `(N, nu)`, or `None` at the
# first instant; `u_ref` is the reference input over the horizon, shape `(N, nu)`. Return
# $\mathbf u^0_k$ as a new array of shape `(N, nu)` (do not modify the inputs).


# %%
def shift_warm_start(u_prev, u_ref):
    """Return u^0 of (16): u_prev shifted by one move, the last reference input appended."""
    ### BEGIN SOLUTION
    u_ref = np.asarray(u_ref, dtype=float)
    if u_prev is None:
        return u_ref.copy()
    return np.vstack([np.asarray(u_prev, dtype=float)[1:], u_ref[-1:]])
    ### END SOLUTION


# %% [check]
check("warm_start_cost", part="a")

# %% [markdown]
# ## (b) The cost (12) of a trajectory
#
# Return $J$ as a float. `Q` weighs the states $i = 0, \dots, N-1$, `R` the inputs and `P` only
# the terminal state $i = N$.


# %%
def trajectory_cost(x, u, x_ref, u_ref, Q, R, P):
    """Return the cost (12) of the trajectory (x, u) with respect to (x_ref, u_ref)."""
    ### BEGIN SOLUTION
    ex = np.asarray(x, dtype=float) - np.asarray(x_ref, dtype=float)
    eu = np.asarray(u, dtype=float) - np.asarray(u_ref, dtype=float)
    stages = sum(ex[i] @ Q @ ex[i] + eu[i] @ R @ eu[i] for i in range(len(eu)))
    return float(stages + ex[-1] @ P @ ex[-1])
    ### END SOLUTION


# %% [check]
check("warm_start_cost", part="b")

# %% [markdown]
# ## (c) $J_0(k)$
#
# `step(x, u)` is the discrete plant $x_{k+1} = F(x_k, u_k)$ (the grader passes
# `pendulum_step`). From the current state `x0`, form $\mathbf u^0$ from `u_prev`, simulate the
# prediction $x_0 = $ `x0`, $x_{i+1} = F(x_i, u^0_i)$, and return its cost (12).


# %%
def warm_start_cost(step, x0, u_prev, x_ref, u_ref, Q, R, P):
    """Return J0(k): the cost (12) of the prediction from x0 under the warm start u^0 of (16)."""
    ### BEGIN SOLUTION
    u0 = shift_warm_start(u_prev, u_ref)
    x = [np.asarray(x0, dtype=float)]
    for i in range(len(u0)):
        x.append(np.asarray(step(x[i], u0[i]), dtype=float))
    return trajectory_cost(np.array(x), u0, x_ref, u_ref, Q, R, P)
    ### END SOLUTION


# %% [check]
check("warm_start_cost")

# %% [markdown]
# ## Question (not graded)
#
# The package linearizes along the prediction under $\mathbf u^0$ itself. Why does that make
# $\delta u = 0$ feasible with cost exactly $J_0(k)$, and what does it imply for the multiplier
# of (15) in the nominal problem (17)?
#
# **Submit** this notebook (or a `.py` file with the three functions).
