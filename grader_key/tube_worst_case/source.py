# %% [markdown]
# # Homework 5 — the outer tube and its worst-case trajectory
#
# By (20) the true state obeys the LTV model plus the Taylor remainder $R_1$. Along a
# linearization trajectory and for any disturbance with $|d - \hat d| \le \rho_d$, the
# deviation $e = x - x^r$ of the *nonlinear* trajectory obeys
# $e_{i+1} = A_i e_i + B_{d,i}\,\delta d_i + R_1$. A remainder bound gives
# $|R_1| \le r(w, \rho)$ whenever $|e| \le w$, so (element-wise absolute values)
#
# $$w_0 = 0, \qquad w_{i+1} = |A_i|\, w_i + |B_{d,i}|\, \rho_i + r(w_i, \rho_i)$$
#
# bounds $|x_i - x^r_i| \le w_i$: the outer tube of Sec. 3. The remainder bound is handed to
# you as a `RemainderBound`: `remainder.bound(dz)` returns $r$ for the half-widths
# `dz = (dx, du, dd)` of a box of deviations, $r_j = \tfrac12\, dz^T M_j\, dz$. The tube is taken
# under the linearization inputs themselves, so `du = 0`.
#
# **Rules.** `contractive_mpc.algorithms` (where the package computes the tube and $J^\Delta$)
# cannot be imported while grading; `Linearization` and `RemainderBound` can. The hidden
# checks use other horizons, matrices with negative entries, zero and non-zero remainder
# bounds, and full (non-diagonal) weights, with `rtol = 1e-9`, `atol = 1e-12`.

# %%
import itertools

import numpy as np

from contractive_mpc.grader.homework.handouts.tube_worst_case import pendulum_tube_example
from contractive_mpc.grader.homework.public import check

lin, remainder, rho_d = pendulum_tube_example()
print("A_0 =", lin.A[0], "\nB_d,0 =", lin.B_d[0].ravel(), "\nr at dz = (0.1, 0.1, 0, 0.5):",
      remainder.bound([0.1, 0.1, 0.0, 0.5]))

# %% [markdown]
# ## (a) The outer tube
#
# `lin` has `lin.A` of shape `(N, nx, nx)` and `lin.B_d` of shape `(N, nx, nd)` (and `lin.u` of
# shape `(N, nu)`); `rho_d` has shape `(N, nd)`. Return the half-widths `w`, shape `(N + 1, nx)`.


# %%
def outer_tube(lin, remainder, rho_d):
    """Return the half-widths w (N + 1, nx) of the outer tube along lin."""
    ### BEGIN SOLUTION
    N, nx = lin.A.shape[0], lin.A.shape[1]
    nu = lin.u.shape[1]
    w = np.zeros((N + 1, nx))
    for i in range(N):
        r = remainder.bound(np.concatenate([w[i], np.zeros(nu), rho_d[i]]))
        w[i + 1] = np.abs(lin.A[i]) @ w[i] + np.abs(lin.B_d[i]) @ rho_d[i] + r
    return w
    ### END SOLUTION


# %% [check]
check("tube_worst_case", part="a")

# %% [markdown]
# ## (b) The worst-case trajectory $\mathbf x^\Delta$
#
# Inside the tube, the state at stage $i$ can be anywhere in the box $x_i \pm w_i$. The
# trajectory with the worst uncertainty takes, at each stage, the point of the box that is
# farthest from the reference in the weighted norm of (12): $Q$ for $i < N$, $P$ for $i = N$.
# A convex quadratic is maximized over a box at a corner, so try the $2^{n_x}$ corners
# $x_i + s \odot w_i$, $s \in \{-1, 1\}^{n_x}$ (`itertools.product` helps). Return `x_delta`,
# shape `(N + 1, nx)`.


# %%
def worst_case_trajectory(x, x_ref, width, Q, P):
    """Return x_delta: at each stage the corner of x_i +- w_i farthest from x_ref_i (Q, terminal P)."""
    ### BEGIN SOLUTION
    x, x_ref, width = (np.asarray(a, dtype=float) for a in (x, x_ref, width))
    N = len(x) - 1
    signs = np.array(list(itertools.product((-1.0, 1.0), repeat=x.shape[1])))
    out = np.empty_like(x)
    for i in range(N + 1):
        W = P if i == N else Q
        corners = x[i] + signs * width[i]
        e = corners - x_ref[i]
        out[i] = corners[np.argmax(np.einsum("vi,ij,vj->v", e, W, e))]
    return out
    ### END SOLUTION


# %% [check]
check("tube_worst_case", part="b")

# %% [markdown]
# ## (c) The worst-case cost $J^\Delta$ of (21)
#
# The package bounds the cost of every trajectory in the tube by the triangle inequality,
# stage by stage: with $|v|_W = \sqrt{v^T W v}$,
#
# $$J^\Delta = \sum_{i=0}^{N-1}\Big[\big(|x_i - x_{ref,i}|_Q + |w_i|_Q\big)^2 + |u_i - u_{ref,i}|_R^2\Big]
# + \big(|x_N - x_{ref,N}|_P + |w_N|_P\big)^2 .$$
#
# Return it as a float. (It is at least the cost of your $\mathbf x^\Delta$ of (b): why?)


# %%
def worst_case_cost(x, u, x_ref, u_ref, width, Q, R, P):
    """Return J^Delta of (21): the triangle-inequality bound of the cost (12) over the tube."""
    ### BEGIN SOLUTION
    x, u, x_ref, u_ref, width = (np.asarray(a, dtype=float) for a in (x, u, x_ref, u_ref, width))
    N = len(u)

    def norm(v, W):
        return float(np.sqrt(v @ W @ v))

    stages = sum((norm(x[i] - x_ref[i], Q) + norm(width[i], Q)) ** 2 + norm(u[i] - u_ref[i], R) ** 2
                 for i in range(N))
    return float(stages + (norm(x[N] - x_ref[N], P) + norm(width[N], P)) ** 2)
    ### END SOLUTION


# %% [check]
check("tube_worst_case")

# %% [markdown]
# ## Question (not graded)
#
# Compute the tube of `pendulum_tube_example()` for growing horizons. Which term makes it
# grow fastest, the linear part or the remainder? What does that mean for the choice of N?
#
# **Submit** this notebook (or a `.py` file with the three functions).
