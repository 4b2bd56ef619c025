# %% [markdown]
# # Homework 4 — the stopping rule and the inner loop of Algorithm 2
#
# At one time instant, Algorithm 2 re-linearizes the plant along its own latest solution and
# solves again, until two consecutive solutions agree:
#
# * Step 1: $\mathbf u^0_k$ = the warm start (16); $q = 0$.
# * Steps 2-5: linearize along $\mathbf u^q_k$, solve the convex problem,
#   $\mathbf u^{*,q}_k = \mathbf u^q_k + \tilde{\mathbf u}^{*,q}_k$.
# * Step 6: if $\|\mathbf u^{*,q}_k - \mathbf u^{*,q-1}_k\|_\infty \le \epsilon$, stop with
#   $\mathbf u^*_k = \mathbf u^{*,q}_k$; else $\mathbf u^{q+1}_k = \mathbf u^{*,q}_k$, $q \leftarrow q + 1$,
#   back to Step 2.
#
# Here $\mathbf u^{*,-1}_k$ stands for $\mathbf u^0_k$, so the first comparison is with the warm start.
# Two decisions of the package (Sec. 4 says the loop "can be stopped at any time"): at most
# `max_iterations` solves, and a solve that fails (it returns `None`) ends the loop, keeping
# the last accepted solution ($\mathbf u^0_k$ if there is none).
#
# The norm is over the whole sequence: the largest $|u_{i,j}|$ over all moves $i$ and inputs $j$.
#
# **How it is graded.** The grader passes your `iterate` a `solve` whose answers it scripts,
# records every argument your loop gives it, and compares the calls, the returned sequence
# and the step sizes with the reference's. `contractive_mpc.algorithms` (which contains the
# loop) cannot be imported while grading.

# %%
import numpy as np

from contractive_mpc.grader.homework.handouts.algorithm2_loop import try_on_pendulum
from contractive_mpc.grader.homework.public import check

# %% [markdown]
# ## (a) The stopping rule of Step 6
#
# `u_new` and `u_old` have shape `(N, nu)`. Return `True` or `False` (a Python or numpy bool).


# %%
def converged(u_new, u_old, eps):
    """Step 6: whether ||u_new - u_old||_inf <= eps over the whole sequence."""
    ### BEGIN SOLUTION
    return bool(np.max(np.abs(np.asarray(u_new, dtype=float) - np.asarray(u_old, dtype=float))) <= eps)
    ### END SOLUTION


# %% [check]
check("algorithm2_loop", part="a")

# %% [markdown]
# ## (b) The loop
#
# `solve(u_q)` performs Steps 2-5 for the sequence `u_q` and returns $\mathbf u^{*,q}$ (an array
# of the same shape) or `None` when the convex problem failed. Return the pair
# `(u_star, steps)`: the sequence the loop ends with, and the list of
# $\|\mathbf u^{*,q} - \mathbf u^q\|_\infty$ of the accepted solutions, in order. Call `solve` at
# most `max_iterations` times.


# %%
def iterate(solve, u0, eps, max_iterations):
    """Algorithm 2 at one instant: return (u_star, steps)."""
    ### BEGIN SOLUTION
    u_q = np.array(u0, dtype=float)
    u_star, steps = u_q, []
    for _ in range(max_iterations):
        u_new = solve(u_q)
        if u_new is None:  # the convex problem failed: keep the last accepted solution
            break
        u_new = np.asarray(u_new, dtype=float)
        steps.append(float(np.max(np.abs(u_new - u_q))))
        u_star = u_new
        if converged(u_new, u_q, eps):
            break
        u_q = u_new
    return u_star, steps
    ### END SOLUTION


# %% [check]
check("algorithm2_loop")

# %% [markdown]
# ## Try it on the pendulum (not graded)
#
# `try_on_pendulum` runs your loop with a real `solve` (linearize along `u`, solve (14)) for the
# swing from $\theta = 1$ rad to rest; `pendulum_solver` (same module) gives you that `solve` and its warm
# start. How many iterations does your loop need for `eps = 1e-3`, and how do the steps
# decrease? What changes if you start further away?

# %% [check]
try_on_pendulum(iterate, x0=(1.0, 0.0), eps=1e-3)

# %% [markdown]
# **Submit** this notebook (or a `.py` file with the two functions).
