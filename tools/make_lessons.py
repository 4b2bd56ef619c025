# ruff: noqa: E501  (the lessons' code is indented here; the notebooks themselves are exempt from E501 in pyproject.toml)
"""Write the lesson notebooks of ``lessons/`` from the Python source in this file.

Usage::

    .venv/bin/python tools/make_lessons.py            # (re)write lessons/*.ipynb
    .venv/bin/python tools/make_lessons.py --check    # exit 1 if a notebook differs from its source

Each lesson is a function returning its cells, built with :func:`md` (markdown) and :func:`code`.
The notebooks are written without outputs and with fixed cell ids, so the same source gives the
same bytes and ``git diff`` shows only real changes. Edit the lessons here, not in Jupyter (or
copy an edit made in Jupyter back here); ``tests/test_lessons.py`` checks that the two agree.
Only ``lessons/*.ipynb`` is written: ``lessons/homework/`` belongs to the homework generator.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from collections.abc import Callable
from pathlib import Path

import nbformat

REPO = Path(__file__).resolve().parents[1]
LESSONS_DIR = REPO / "lessons"

KERNELSPEC = {"display_name": "Python 3 (ipykernel)", "language": "python", "name": "python3"}

Cell = tuple[str, str]


def md(text: str) -> Cell:
    """A markdown cell (the text is dedented and stripped)."""
    return ("markdown", textwrap.dedent(text).strip("\n"))


def code(text: str) -> Cell:
    """A code cell (the text is dedented and stripped)."""
    return ("code", textwrap.dedent(text).strip("\n"))


def build_notebook(cells: list[Cell]) -> nbformat.NotebookNode:
    """A v4 notebook without outputs, cell ids ``c01``, ``c02``, ... in order."""
    nb = nbformat.v4.new_notebook()
    nb.metadata = {"kernelspec": dict(KERNELSPEC), "language_info": {"name": "python"}}
    for i, (kind, source) in enumerate(cells, start=1):
        cell = nbformat.v4.new_markdown_cell(source) if kind == "markdown" else nbformat.v4.new_code_cell(source)
        cell.id = f"c{i:02d}"
        nb.cells.append(cell)
    nbformat.validate(nb)
    return nb


IMPORTS = code("""
    import warnings

    import matplotlib.pyplot as plt
    import numpy as np

    import contractive_mpc as cm
    from contractive_mpc import plotting, settings
    from contractive_mpc.simulation import simulate

    np.set_printoptions(precision=4, suppress=True, linewidth=110)
    # cvxpy warns "Solution may be inaccurate" when Clarabel stops at reduced accuracy. The package then
    # checks the point against every constraint before it uses it and keeps the solver status in the
    # result (contractive_mpc/algorithms/plain.py), so the warning adds nothing to a lesson.
    warnings.filterwarnings("ignore", message="Solution may be inaccurate")
    # CONTRACTIVE_MPC_FAST=1 shortens every closed loop (the test suite turns it on).
    print("fast mode:", settings.fast_mode())
""")


# =============================================================================================
# 01: the pendulum, linearized by hand; one step of (14); a short closed loop
# =============================================================================================


def lesson_01() -> list[Cell]:
    return [
        md(r"""
        # Lesson 1: linearize a pendulum, solve one step of (14), close the loop

        The paper (Murillo, Sánchez, Giovanini, *Iterated non-linear model predictive control based on
        tubes and contractive constraints*) controls a 12-state quadcopter. Every idea of Sec. 2 fits on
        a screen for a 2-state plant, so this lesson uses a damped pendulum first:

        $$\dot\theta = \omega, \qquad
          \dot\omega = -\frac{g}{l}\sin\theta - \frac{c}{m l^2}\,\omega + \frac{\tau + \tau_d}{m l^2},$$

        with $g = 9.81\ \mathrm{m/s^2}$, $l = 1$ m, $m = 1$ kg, $c = 0.1$ N m s/rad, the input torque
        $u = \tau$ bounded by $|\tau| \le 5$ N m (the set $\mathcal U$) and a disturbance torque
        $d = \tau_d$. The plan of the paper's Sec. 2:

        1. discretize, $x_{k+1} = f(x_k, u_k, d_k)$ (1) — here one RK4 map $F$ with $T_s = 0.1$ s;
        2. linearize along a trajectory, the LTV model (9) with the Jacobians (11)
           $$\tilde x_{k+1|k} = A_{k|k}\tilde x_{k|k} + B_{u,k|k}\tilde u_{k|k} + B_{d,k|k}\tilde d_{k|k},\qquad
             A = \frac{\partial f}{\partial x}\Big|_{(*)},\ B_u = \frac{\partial f}{\partial u}\Big|_{(*)},\
             B_d = \frac{\partial f}{\partial d}\Big|_{(*)};$$
        3. minimize the quadratic cost (12) subject to (9) and $u \in \mathcal U$: the convex problem (14),
           once per sampling instant (Algorithm 1).
        """),
        IMPORTS,
        code("""
            pendulum = cm.Pendulum()
            p = pendulum.params
            print(p)
            print("states", pendulum.state_names, "| input", pendulum.input_names, "| disturbance", pendulum.disturbance_names)
            print(f"U = [{pendulum.input_lower[0]:g}, {pendulum.input_upper[0]:g}] N m")
        """),
        md(r"""
        ## 1. The Jacobians by hand

        Hold the pendulum at $\theta^* = 0.5$ rad: at rest this needs the torque
        $\tau^* = m g l \sin\theta^*$. Differentiating the right-hand side at $(\theta^*, 0, \tau^*)$ gives
        the *continuous-time* Jacobians

        $$A_c = \begin{bmatrix} 0 & 1 \\ -\frac{g}{l}\cos\theta^* & -\frac{c}{m l^2}\end{bmatrix},\qquad
          B_c = B_{d,c} = \begin{bmatrix} 0 \\ \frac{1}{m l^2}\end{bmatrix}.$$

        The controller does not use $A_c$: it uses the derivatives of the *discrete* map $F$ (RK4, 2
        substeps over $T_s$; `contractive_mpc/discretization.py`), the same map the simulator steps.
        Because $F(x, u, d) = x + T_s f(x, u, d) + O(T_s^2)$,

        $$A = \frac{\partial F}{\partial x} = I + T_s A_c + O(T_s^2),\qquad B = T_s B_c + O(T_s^2),$$

        and at an equilibrium, where the linearized flow is exactly $e^{A_c t}$, RK4 reproduces
        $e^{A_c T_s}$ up to its own truncation error, $O(T_s^5)$.
        """),
        code("""
            theta_star = 0.5                                           # rad
            tau_star = p.mass * p.g * p.length * np.sin(theta_star)    # N m, holds theta_star at rest
            x_star, u_star, d_star = np.array([theta_star, 0.0]), np.array([tau_star]), np.zeros(1)
            print(f"tau* = {tau_star:.4f} N m;  f(x*, u*, 0) = {pendulum.f(x_star, u_star, d_star)}  (an equilibrium)")

            inertia = p.mass * p.length**2
            A_c = np.array([[0.0, 1.0],
                            [-p.g / p.length * np.cos(theta_star), -p.damping / inertia]])
            B_c = np.array([[0.0],
                            [1.0 / inertia]])
            print("A_c =\\n", A_c, "\\nB_c =\\n", B_c)
        """),
        md(r"""
        `linearize(model, x, u, d)` takes a trajectory, time-major: states of shape $(N+1, n_x)$, inputs
        $(N, n_u)$, disturbances $(N, n_d)$. A one-step trajectory that stays at $x^*$ gives $A$ and $B$ at
        the equilibrium.
        """),
        code("""
            import scipy.linalg

            model = cm.DiscreteModel(pendulum)          # RK4, 2 substeps, Ts = 0.1 s
            Ts = model.Ts
            lin = cm.linearize(model, np.vstack([x_star, x_star]), u_star[None, :], d_star[None, :])
            A, B = lin.A[0], lin.B_u[0]
            print("A (exact derivative of F) =\\n", A)
            print("I + Ts A_c =\\n", np.eye(2) + Ts * A_c)
            print("expm(A_c Ts) =\\n", scipy.linalg.expm(A_c * Ts))
            print("B =", B.ravel(), "  Ts B_c =", (Ts * B_c).ravel(), "  B_d =", lin.B_d[0].ravel())
            print("residual F(x*, u*, 0) - x* =", lin.residual[0])
        """),
        md(r"""
        How fast do they agree? Halve $T_s$ a few times: the Euler difference $|A - (I + T_s A_c)|$ should
        fall by 4 per halving (second order), the difference to $e^{A_c T_s}$ by 32 (fifth order).
        """),
        code("""
            rows = []
            for h in (0.2, 0.1, 0.05, 0.025, 0.0125):
                lin_h = cm.linearize(cm.DiscreteModel(pendulum, Ts=h), np.vstack([x_star, x_star]),
                                     u_star[None, :], d_star[None, :])
                A_h, B_h = lin_h.A[0], lin_h.B_u[0]
                rows.append((h, np.abs(A_h - np.eye(2) - h * A_c).max(), np.abs(B_h - h * B_c).max(),
                             np.abs(A_h - scipy.linalg.expm(A_c * h)).max()))
            rows = np.array(rows)
            print(f"{'Ts':>7} {'|A-(I+Ts A_c)|':>15} {'/Ts^2':>7} {'|B-Ts B_c|':>11} {'|A-expm(A_c Ts)|':>17} {'/Ts^5':>7}")
            for h, ea, eb, ex in rows:
                print(f"{h:7.4f} {ea:15.3e} {ea / h**2:7.3f} {eb:11.3e} {ex:17.3e} {ex / h**5:7.3f}")

            with plotting.style():
                fig, ax = plt.subplots(figsize=(6, 3.6))
                ax.loglog(rows[:, 0], rows[:, 1], "o-", label=r"$|A - (I + T_s A_c)|$")
                ax.loglog(rows[:, 0], rows[:, 3], "s-", label=r"$|A - e^{A_c T_s}|$")
                ax.loglog(rows[:, 0], rows[:, 1][1] * (rows[:, 0] / 0.1) ** 2, "k:", linewidth=1, label=r"slope 2")
                ax.loglog(rows[:, 0], rows[:, 3][1] * (rows[:, 0] / 0.1) ** 5, "k--", linewidth=1, label=r"slope 5")
                ax.set_xticks(rows[:, 0], labels=[f"{h:g}" for h in rows[:, 0]], minor=False)
                ax.minorticks_off()
                ax.set_xlabel("sampling period $T_s$ [s]")
                ax.set_ylabel("max. entry difference")
                ax.set_title("discrete A against its approximations")
                ax.legend()
                plt.show()
        """),
        md(r"""
        Away from an equilibrium there is no closed form to compare with, but the Jacobians must still be
        the derivatives of $F$. Check them against central finite differences of `model.step` at a
        swinging state. `linearize_rollout(model, x0, u, d)` linearizes along the *nonlinear prediction*
        from `x0`, which is what every controller of the package does (Algorithm 1, Step 1-2).
        """),
        code("""
            x1, u1 = np.array([1.0, -0.5]), np.array([2.0])
            lin1 = cm.linearize_rollout(model, x1, u1[None, :])        # d omitted: zero disturbance
            h = 1e-6
            A_fd = np.column_stack([(model.step(x1 + h * e, u1) - model.step(x1 - h * e, u1)) / (2 * h) for e in np.eye(2)])
            B_fd = ((model.step(x1, u1 + h) - model.step(x1, u1 - h)) / (2 * h))[:, None]
            a_err, b_err = np.abs(A_fd - lin1.A[0]).max(), np.abs(B_fd - lin1.B_u[0]).max()
            print("A =\\n", lin1.A[0], "\\nfinite differences =\\n", A_fd)
            print(f"max |A - A_fd| = {a_err:.1e},  max |B - B_fd| = {b_err:.1e}")
            assert a_err < 1e-7 and b_err < 1e-7
        """),
        md(r"""
        ## 2. One step of problem (14)

        The cost (12) over a horizon of $N$ steps, with $\tilde x = x - x^{\mathrm{ref}}$ and
        $\tilde u = u - u^{\mathrm{ref}}$:

        $$\mathcal J(k) = \sum_{i=0}^{N-1}\left[\tilde x_{k+i|k}^T Q\,\tilde x_{k+i|k}
            + \tilde u_{k+i|k}^T R\,\tilde u_{k+i|k}\right] + \tilde x_{k+N|k}^T P\,\tilde x_{k+N|k}.$$

        Problem (14) minimizes it over $u \in \mathcal U$ subject to the LTV model (9). `PlainNMPC` builds it
        once in cvxpy with `Parameter`s. Its decision variables are the deviations `dx`, `du` from the
        *linearization trajectory*: the nonlinear prediction from $x_k$ under the warm start $u^0$ of (16)
        (at the first instant, the reference input). The cost is measured from the *reference*
        (decision 1 of `contractive_mpc/algorithms/plain.py`). We take $N = 10$ (1 s),
        $Q = \mathrm{diag}(10, 1)$, $R = 0.1$; the terminal weight $P$ is the package's default (lesson 2
        explains it). Start hanging at rest and ask for $\theta^{\mathrm{ref}} = 0.5$ rad, held by
        $u^{\mathrm{ref}} = \tau^*$.
        """),
        code("""
            N = 10
            Q, R = np.diag([10.0, 1.0]), np.array([[0.1]])
            ctrl = cm.PlainNMPC(model, Q, R, horizon=N)

            x0 = np.zeros(2)                                  # hanging, at rest
            x_ref = np.tile([theta_star, 0.0], (N + 1, 1))    # (N + 1, nx), time-major
            u_ref = np.full((N, 1), tau_star)                 # (N, nu)
            d_hat = np.zeros((N, 1))                          # disturbance estimate over the horizon
            res = ctrl.solve(x0, x_ref, u_ref, d_hat)
            print("status:", res.status, "| J =", round(res.J, 4), "| J0 (cost of the warm start) =", round(res.J0, 4))
            print("u* =", res.u[:, 0], "N m")
            print("active:", res.active)
        """),
        md(r"""
        The constraints are grouped by the paper's equation numbers and can be printed as cvxpy sees them.
        `A` and `B_u` are one stacked `Parameter` each; `A[0:2, 0:2]` is $A_{k|k}$, `c` the affine residual of
        the linearization (zero along a rollout).
        """),
        code("""
            for label, group in ctrl.constraints.items():
                print(f"{label!r}: {len(group)} constraint(s)")
            print()
            for con in ctrl.constraints["(14) LTV model (9)"][:2]:
                print(con)
            for con in ctrl.constraints["U"]:
                print(con)
            print("\\nA_{k|k} =\\n", ctrl.A[0].value, "\\nB_{k|k} =", ctrl.B[0].value.ravel())

            # At the first instant the warm start is u_ref, so the model is the linearization along its rollout.
            lin0 = cm.linearize_rollout(model, x0, u_ref, d_hat)
            assert np.allclose(ctrl.A[0].value, lin0.A[0]) and np.allclose(ctrl.B[0].value, lin0.B_u[0])
        """),
        md(r"""
        The objective is (12) written as sums of squares of factored weights ($L^T L = Q$, ...; cvxpy prints
        $\|v\|^2$ as `quad_over_lin(v, 1)`). Its value at the solution is `res.J`, and
        `trajectory_cost` evaluates (12) on any trajectory: on the LTV prediction of $u^*$ it gives $J$, on
        the rollout of the warm start it gives $J_0$.
        """),
        code("""
            print(ctrl.problem.objective)
            print("P =\\n", ctrl.P)
            J_check = cm.trajectory_cost(res.x, res.u, x_ref, u_ref, Q, R, ctrl.P)
            J0_check = cm.trajectory_cost(lin0.x, u_ref, x_ref, u_ref, Q, R, ctrl.P)
            print(f"J: solver {res.J:.6f}, (12) on the LTV prediction {J_check:.6f}")
            print(f"J0: reported {res.J0:.6f}, (12) on the warm-start rollout {J0_check:.6f}")

            x_true = model.rollout(x0, res.u, d_hat)          # what F does with u*
            print("LTV prediction of theta over the horizon:", res.x[:, 0])
            print("nonlinear rollout of theta:              ", x_true[:, 0])
            print(f"linearization error: {np.abs(x_true - res.x).max():.3e}")
        """),
        md(r"""
        ### Dual values

        The first move sits on the torque bound. The multiplier $\lambda_i \ge 0$ of
        $\tilde u_i \le \bar u - u^r_i$ is the sensitivity of the optimal cost to that bound:
        raising $\bar u$ by $\delta$ lowers $\mathcal J^*$ by about $\sum_i \lambda_i\,\delta$. Read the
        duals from the constraints themselves (`ctrl.constraints["U"]` holds the lower and the upper
        bound) or with `ctrl.dual("U")`, which stacks the group: `[lower, upper]`. Then check the
        prediction by solving again with a 0.01 N m larger bound.
        """),
        code("""
            from dataclasses import replace

            lower, upper = ctrl.constraints["U"]
            print("dual of the lower bound:", lower.dual_value[:, 0])
            print("dual of the upper bound:", upper.dual_value[:, 0])
            print("ctrl.dual('U') stacks [lower, upper]:", np.allclose(ctrl.dual("U"), [lower.dual_value, upper.dual_value]))
            assert np.allclose(ctrl.dual("U"), [lower.dual_value, upper.dual_value])

            delta = 0.01
            wider = cm.PlainNMPC(cm.DiscreteModel(cm.Pendulum(replace(p, torque_limit=p.torque_limit + delta))),
                                 Q, R, horizon=N)
            res_wider = wider.solve(x0, x_ref, u_ref, d_hat)
            predicted = -upper.dual_value.sum() * delta
            print(f"change of J* for a {delta} N m wider bound: predicted {predicted:.5f}, measured {res_wider.J - res.J:.5f}")
            assert res.status == "optimal" and "U" in res.active
            assert np.isclose(res_wider.J - res.J, predicted, rtol=0.05)
        """),
        md(r"""
        ## 3. A short closed loop

        `simulate(controller, scenario)` runs Algorithm 1: at each instant it reads the reference over the
        horizon, hands the controller the last measured disturbance held over the horizon (footnote 1 of
        the paper), applies the first move to the plant with the *true* disturbance, and logs everything.
        It reads only `Ts`, `x0`, `wind` (one row per step), `n_steps`, `reference(t)` (returning the
        reference states and inputs at the times `t`), `name` and `seed` from the scenario, so a small class
        will do. Ours swings the pendulum to 0.5 rad at $t = 0.5$ s and to $-0.3$ rad at $t = 4$ s, with a
        random disturbance torque of at most 0.3 N m; the reference input is always the torque that holds
        the reference angle.
        """),
        code("""
            class SwingScenario:
                \"\"\"Swing to a sequence of target angles; the attributes simulate() reads.\"\"\"

                name = "pendulum_swing"

                def __init__(self, n_steps, *, Ts=0.1, seed=0, gust=0.3):
                    self.Ts, self.n_steps, self.seed = Ts, n_steps, seed
                    self.x0 = np.zeros(2)
                    self.wind = np.random.default_rng(seed).uniform(-gust, gust, size=(n_steps, 1))  # N m

                def theta_ref(self, t):
                    return np.select([t < 0.5, t < 4.0], [0.0, 0.5], -0.3)

                def reference(self, t):
                    theta = self.theta_ref(np.atleast_1d(t))
                    x_ref = np.column_stack([theta, np.zeros_like(theta)])
                    u_ref = (p.mass * p.g * p.length * np.sin(theta))[:, None]   # holds theta at rest
                    return x_ref, u_ref

            swing = SwingScenario(n_steps=settings.steps(80, 30))   # 8 s, or 3 s in fast mode
            result = simulate(ctrl, swing)
            print(result.summary())
        """),
        code("""
            t = result.t
            with plotting.style():
                fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(8, 5))
                ax1.plot(t, result.x[:-1, 0], **plotting.algorithm_style("plain", label="plain NMPC (14), N = 10"))
                ax1.step(t, result.x_ref[:, 0], where="post", **plotting.REFERENCE_STYLE)
                ax1.set_ylabel(r"$\\theta$ [rad]")
                ax1.legend(loc="upper right")
                ax2.step(t, result.u[:, 0], where="post", **plotting.algorithm_style("plain", label=r"$\\tau$"))
                ax2.step(t, result.u_ref[:, 0], where="post", **plotting.REFERENCE_STYLE)
                for bound in (pendulum.input_lower[0], pendulum.input_upper[0]):
                    ax2.axhline(bound, color="0.4", linestyle=":", linewidth=1)
                ax2.set_ylabel(r"torque $\\tau$ [N m]")
                ax2.set_xlabel("time $t$ [s]")
                fig.suptitle("pendulum swing, closed loop")
                plt.show()
        """),
        code("""
            final_error = abs(result.x[-1, 0] - swing.theta_ref(result.n_steps * swing.Ts))
            print(f"final angle error {final_error:.4f} rad; fallbacks {result.fallback_count}")
            assert result.completed and result.fallback_count == 0
            assert np.all(np.abs(result.u) <= p.torque_limit + 1e-6)
            assert final_error < 0.05
        """),
        md(r"""
        ## Questions

        1. $A$ agrees with $I + T_s A_c$ only to $O(T_s^2)$. Why does (9) use the exact derivative of the
           discrete map $F$ rather than the Euler matrix, given that the simulated plant *is* $F$? What
           would the LTV prediction error look like with the Euler matrix?
        2. Only the upper bound of the first move has a positive multiplier. Why that stage?
           Predict from the duals how much $\mathcal J^*$ would fall if the bound were 5.5 N m, and check
           it: where does the first-order prediction stop being accurate, and why?
        3. Set `u_ref` to zero instead of the torque that holds the target and run the closed loop again.
           What happens to the final angle, and which term of (12) is responsible?
        """),
    ]


# =============================================================================================
# 02: the terminal weight (13)
# =============================================================================================


def lesson_02() -> list[Cell]:
    return [
        md(r"""
        # Lesson 2: the terminal weight (13), and why the quadcopter has none

        The cost (12) ends with $\tilde x_{k+N|k}^T P_{k|k}\,\tilde x_{k+N|k}$, and the paper chooses $P$ from
        the Lyapunov equation

        $$P_{k|k} - A_{k|k}^T P_{k|k} A_{k|k} = Q. \tag{13}$$

        Its solution is the infinite sum $P = \sum_{j \ge 0} (A^T)^j Q A^j$, the cost of letting the LTV
        model run freely after the horizon. The sum converges for every $Q$ only if $A$ is *Schur stable*,
        all eigenvalues strictly inside the unit circle. Sec. 5.1 says $P$ "was computed at each sampling
        interval using (13)", with $Q$ of (23):

        $$Q = \mathrm{diag}(10, 1, 100, 10, 0, 10, 0, 10, 0, 10, 0, 10), \qquad R = \mathrm{diag}(0.1, 0.1, 0.1, 0.1).$$

        This lesson looks at $A$ of the quadcopter at hover, shows that (13) has no solution there, and
        what the package does instead (`contractive_mpc/cost.py`).
        """),
        IMPORTS,
        code("""
            import scipy.linalg

            from contractive_mpc.scenarios import climb_forward_land

            quad = cm.Quadcopter()
            model = cm.DiscreteModel(quad)                 # RK4, Ts = 0.1 s
            scenario = climb_forward_land(seed=0)
            Q, R = scenario.Q, scenario.R                  # eq. (23)

            x_hover, u_hover = quad.equilibrium_state(), quad.equilibrium_input()
            print(f"hover rotor speed {u_hover[0]:.2f} rad/s")
            lin = cm.linearize(model, np.vstack([x_hover, x_hover]), u_hover[None, :], np.zeros((1, quad.nd)))
            A, B = lin.A[0], lin.B_u[0]
            eig = np.linalg.eigvals(A)
            print("1 - |eigenvalues of A| =", np.array2string(np.sort(1 - np.abs(eig)), precision=2, floatmode="maxprec"))
            print("spectral radius =", np.abs(eig).max())
            for name, a in zip(quad.state_names, np.diag(A), strict=True):
                print(f"  A[{name:>5}, {name:<5}] = {a:.8f}")
        """),
        md(r"""
        All twelve eigenvalues lie on the unit circle or within $3\cdot 10^{-5}$ of it. Linearized at
        hover, the quadcopter is a chain of integrators: positions integrate velocities, Euler angles
        integrate body rates, and the drag terms that would pull the eigenvalues inside are tiny
        ($\mu/m = 10^{-5}$ s$^{-1}$ on $u, v$; $k\rho A/I \approx 3\cdot 10^{-4}$ s$^{-1}$ on the rates; the
        quadratic drag $w|w|$ has zero slope at $w = 0$). The diagonal of $A$ above shows which state
        carries which eigenvalue.

        The package offers (13) as the paper states it and refuses it with an explanation when $A$ is not
        Schur stable:
        """),
        code("""
            try:
                cm.terminal_weight(A, B, Q, R, method="lyapunov")
            except cm.IllPosedTerminalWeightError as err:
                print(type(err).__name__ + ":", err)
        """),
        md(r"""
        What would a Lyapunov solver return if asked anyway? `scipy.linalg.solve_discrete_lyapunov` solves
        $X - M X M^T = Q$, so we pass $M = A^T$. The "solution" is numerical garbage: entries of size
        $10^{65}$, indefinite, and it does not even satisfy (13).
        """),
        code("""
            P_bad = scipy.linalg.solve_discrete_lyapunov(A.T, Q)
            sym = 0.5 * (P_bad + P_bad.T)
            print(f"max |P| = {np.abs(P_bad).max():.2e}")
            print(f"eigenvalues of P from {np.linalg.eigvalsh(sym).min():.2e} to {np.linalg.eigvalsh(sym).max():.2e}")
            print(f"residual max |P - A^T P A - Q| = {np.abs(P_bad - A.T @ P_bad @ A - Q).max():.2e}")
        """),
        md(r"""
        For contrast, the damped pendulum of lesson 1, hanging at rest, *is* Schur stable (friction pulls
        both eigenvalues inside), and (13) has the positive definite solution the paper expects:
        """),
        code("""
            pend = cm.DiscreteModel(cm.Pendulum())
            lin_p = cm.linearize(pend, np.zeros((2, 2)), np.zeros((1, 1)), np.zeros((1, 1)))
            A_p, B_p, Q_p, R_p = lin_p.A[0], lin_p.B_u[0], np.diag([10.0, 1.0]), np.array([[0.1]])
            P_p = cm.terminal_weight(A_p, B_p, Q_p, R_p, method="lyapunov")
            print("|eig(A)| =", np.abs(np.linalg.eigvals(A_p)))
            print("P =\\n", P_p)
            print(f"residual of (13): {np.abs(P_p - A_p.T @ P_p @ A_p - Q_p).max():.1e}")
        """),
        md(r"""
        ## What the package does instead: the DARE with $Q + \varepsilon I$

        The default, `method="dare"`, solves the discrete algebraic Riccati equation

        $$P = A^T P A - A^T P B\,(R + B^T P B)^{-1} B^T P A + Q + \varepsilon I,$$

        the cost-to-go of the LQR controller $u = Kx$, $K = -(R + B^T P B)^{-1}B^T P A$. Rearranged it reads

        $$P - (A + BK)^T P\,(A + BK) = Q + \varepsilon I + K^T R K,$$

        which is (13) written for the *closed loop* $A + BK$: the terminal cost is still the infinite-horizon
        cost of the tail, but of a tail that is stabilized instead of left to drift. $P$ is computed at the
        hover of the predicted heading and cached (`PlainNMPC(terminal="dare")`, the default).
        """),
        code("""
            P = cm.terminal_weight(A, B, Q, R)               # method="dare", regularization=10 (cost.DARE_REGULARIZATION)
            K = -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
            A_cl = A + B @ K
            lhs = P - A_cl.T @ P @ A_cl
            rhs = Q + np.eye(quad.nx) + K.T @ R @ K
            print(f"P: eigenvalues from {np.linalg.eigvalsh(P).min():.3f} to {np.linalg.eigvalsh(P).max():.1f}")
            print(f"(13) for the closed loop, relative residual {np.abs(lhs - rhs).max() / np.abs(rhs).max():.1e}")
            print("spectral radius of A + BK:", np.abs(np.linalg.eigvals(A_cl)).max())

            with plotting.style():
                fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 4))
                circle = np.exp(1j * np.linspace(0, 2 * np.pi, 400))
                for ax in (ax1, ax2):
                    ax.plot(circle.real, circle.imag, color="0.6", linewidth=1)
                    ax.plot(eig.real, eig.imag, "x", color="black", markersize=9, label="A (open loop)")
                    ev_cl = np.linalg.eigvals(A_cl)
                    ax.plot(ev_cl.real, ev_cl.imag, "o", mfc="none", color=plotting.ALGORITHM_COLORS["iterated"],
                            label="A + BK (DARE)")
                    ax.set_aspect("equal")
                    ax.set_xlabel("Re")
                ax1.set_ylabel("Im")
                ax1.set_title("eigenvalues")
                ax1.legend(loc="lower left", fontsize=9)
                ax2.set_xlim(0.75, 1.05)
                ax2.set_ylim(-0.15, 0.15)
                ax2.set_title("zoom near 1")
                plt.show()
        """),
        md(r"""
        ## Why the regularization $\varepsilon I$

        $Q$ of (23) puts zero weight on $v$, $\phi$, $\psi$ and $q$. The yaw $\psi$ is an undamped integrator
        that $Q$ does not see, so $(A, Q^{1/2})$ is not detectable and the Riccati equation with $Q$ alone
        has no stabilizing solution. A tiny $\varepsilon$ makes it solvable, but leaves the yaw mode of
        $A + BK$ essentially on the unit circle: the terminal cost "allows" the yaw to drift. The slowest
        closed-loop eigenvalue $\lambda$ tells how slowly: its time constant is $-T_s/\ln|\lambda|$.
        """),
        code("""
            print(f"{'epsilon':>8}  {'slowest |lambda(A+BK)|':>22}  {'time constant':>13}")
            P_by_eps = {}
            for eps in (0.0, 1e-6, 1e-2, 1.0, 10.0):
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore", RuntimeWarning)   # scipy warns about the eigenvalue pair at 1
                        P_eps = cm.terminal_weight(A, B, Q, R, regularization=eps)
                except (np.linalg.LinAlgError, ValueError) as err:
                    print(f"{eps:8g}  no solution: {type(err).__name__}: {err}")
                    continue
                P_by_eps[eps] = P_eps
                K_eps = -np.linalg.solve(R + B.T @ P_eps @ B, B.T @ P_eps @ A)
                lam, vec = np.linalg.eig(A + B @ K_eps)
                i = np.argmax(np.abs(lam))
                slowest, mode = np.abs(lam[i]), quad.state_names[np.argmax(np.abs(vec[:, i]))]
                print(f"{eps:8g}  {slowest:22.6f}  {-model.Ts / np.log(slowest):11.1f} s   (mode mostly in {mode})")
        """),
        md(r"""
        Does it matter in closed loop? Fly the first part of the Sec. 5.1 maneuver (lesson 3) with plain
        NMPC at $N = 3$ and three terminal weights: $\varepsilon = 10^{-6}$, $\varepsilon = 1$ and the default
        $\varepsilon = 10$ (`cost.DARE_REGULARIZATION`).
        A matrix passed as `terminal=` is used at every instant; that is fine here because the yaw
        reference of Sec. 5.1 is 0, the heading at which $P$ was computed.
        """),
        code("""
            n_steps = settings.steps(400, 150)
            runs = {}
            for eps in (1e-6, 1.0, 10.0):
                ctrl = cm.PlainNMPC(model, Q, R, horizon=3, terminal=P_by_eps[eps])
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)   # a run that blows up stops early, with .error set
                    runs[eps] = simulate(ctrl, scenario, n_steps=n_steps)
                s = runs[eps].summary()
                print(f"epsilon = {eps:g}: {s['n_steps']} steps, max position error {s['max_position_error']:.2f} m, "
                      f"error: {runs[eps].error or 'none'}")

            with plotting.style():
                fig, axes = plt.subplots(1, 3, figsize=(11, 3.6), sharex=True)
                for eps, style in ((1e-6, {"color": plotting.ALGORITHM_COLORS["plain"], "linestyle": "--"}),
                                   (1.0, {"color": plotting.ALGORITHM_COLORS["tube"], "linestyle": ":"}),
                                   (10.0, {"color": plotting.ALGORITHM_COLORS["iterated"]})):
                    r = runs[eps]
                    for ax, j, name in zip(axes, (1, 2, 8), ("east $e$ [m]", "height $h$ [m]", r"yaw $\\psi$ [rad]"), strict=True):
                        ax.plot(r.t, r.x[:-1, j], label=rf"$\\varepsilon$ = {eps:g}", **style)
                        ax.set_ylabel(name)
                for ax, j in zip(axes, (1, 2, 8), strict=True):
                    ax.plot(runs[10.0].t, runs[10.0].x_ref[:, j], **plotting.REFERENCE_STYLE)
                    ax.set_xlabel("time $t$ [s]")
                    ax.set_ylim(-3, 5)
                axes[0].legend(loc="upper left")
                fig.suptitle("Sec. 5.1 with plain NMPC, N = 3, three terminal weights")
                plt.show()
        """),
        code("""
            good, weak = runs[10.0], runs[1e-6]
            assert good.completed and good.fallback_count == 0
            assert good.summary()["max_position_error"] < 1.5
            assert weak.summary()["max_position_error"] > 3 * good.summary()["max_position_error"]
            assert np.abs(np.linalg.eigvals(A)).max() >= 1 - 1e-9 > np.abs(np.linalg.eigvals(A_cl)).max()
        """),
        md(r"""
        ## Questions

        1. From the diagonal of $A$, which states carry the eigenvalues that are exactly 1 and which carry
           $1 - 3\cdot 10^{-5}$? Which physical terms of (45) would have to be larger for (13) to be solvable?
        2. With $\varepsilon = 10^{-6}$ the Riccati equation has a solution and its slowest closed-loop mode is the
           yaw, yet in the closed loop the *east* position departs first, when the forward motion starts at
           $t = 10$ s. Plot the roll, the yaw and the rotor speeds of that run and propose an explanation.
           (The N = 3 controller is not the LQR: it is re-linearized along the flight, and $P$ was computed at hover.)
        3. On this wind seed $\varepsilon = 1$ flies as well as $\varepsilon = 10$, yet over ten seeds it loses four
           to six flights in ten (lateral divergence; `cost.DARE_REGULARIZATION` gives the numbers) while
           $\varepsilon \ge 3$ loses none. Repeat the closed loop above for `climb_forward_land(seed)` with a few
           seeds and both values. What does a larger $\varepsilon$ change in $P$, and why does that damp the
           lateral mode that the weights (23) leave unweighted ($v$, $\phi$)?
        4. The paper reports that $P$ was computed from (13) at every sampling instant. Propose what its
           authors may have done in practice (for example around a non-hover trajectory, or with a
           different $A$), and test one proposal with `terminal_weight`.
        """),
    ]


# =============================================================================================
# 03: Sec. 5.1, Figs. 1-2
# =============================================================================================

QUAD_SETUP = code("""
    model = cm.DiscreteModel(cm.Quadcopter())      # Appendix D, RK4 with Ts = 0.1 s
""")


def lesson_03() -> list[Cell]:
    return [
        md(r"""
        # Lesson 3: climb, move forward, land (Sec. 5.1, Figs. 1 and 2)

        The first maneuver of the paper: the quadcopter of Appendix D starts on the ground and climbs at
        $\dot h = 0.15$ m/s; at about $t = 10$ s it starts moving forward along the north axis; at
        $t = 20$ s it reaches $h_{sp} = 3$ m and keeps moving forward for 5 s more; at $t = 25$ s it starts
        to land and is back on the ground 10 s later. Colored wind gusts between $-1$ N and $1$ N act at
        its centre of gravity (Fig. 1). The controller is the iterated robust NMPC (Algorithm 2 around
        problem (22)) with $N = 3$, $T_s = 0.1$ s and the weights

        $$Q = \mathrm{diag}(10, 1, 100, 10, 0, 10, 0, 10, 0, 10, 0, 10), \qquad
          R = \mathrm{diag}(0.1, 0.1, 0.1, 0.1) \tag{23}$$

        on the state $x = [n\ e\ h\ u\ v\ w\ \phi\ \theta\ \psi\ p\ q\ r]^T$ (43) and the rotor speeds
        $u = [\Omega_0\ \Omega_1\ \Omega_2\ \Omega_3]^T$ (44). Problem (22) is (14) plus the two contractive
        constraints

        $$\mathcal J(k) \le \mathcal J_0(k) \quad (15), \qquad \mathcal J^\Delta(k) \le \mathcal J_0^\Delta(k) \quad (21),$$

        where $\mathcal J_0$ is the cost of the warm start $\mathbf u^0_k$ of (16) and $\mathcal J^\Delta$
        the cost of the worst trajectory in the outer tube (lesson 7). The terminal weight is the DARE
        solution of lesson 2, since (13) has none at hover.

        The figures in `figures/` (`python -m contractive_mpc figures`, data from
        `contractive_mpc.figures.fig2_climb_data`) come from the same closed loop and are drawn with the
        same `contractive_mpc.plotting` helpers used below; here we build the controller and run the loop
        ourselves.
        """),
        IMPORTS,
        code("""
            from contractive_mpc.scenarios import climb_forward_land

            scenario = climb_forward_land(seed=0)
            print(scenario.caption())
            print("\\nvalues the paper does not give (scenario.values):")
            for key, (value, unit) in scenario.values.items():
                print(f"  {key:<30} {value:g} {unit}")
            print("diag Q =", np.diag(scenario.Q), " diag R =", np.diag(scenario.R))
        """),
        md(r"""
        ## Fig. 1: the wind

        One seeded realisation per scenario, so every controller flies through the same gusts: a force in
        newtons in the inertial frame (north, east, up), each component a first-order Gauss-Markov process
        mapped onto $[-1, 1]$ N (`contractive_mpc/scenarios.py`, `colored_wind`).
        """),
        code("""
            bound = scenario.wind_bound
            with plotting.style():
                fig, ax = plt.subplots(figsize=(8, 3.6))
                for j, axis in enumerate(plotting.AXES):
                    ax.plot(scenario.times, scenario.wind[:, j], **plotting.axis_style(axis, label=f"$d$ {axis}"))
                for b in (-bound, bound):
                    ax.axhline(b, color="0.4", linewidth=0.9, linestyle=":")
                ax.set_ylim(-1.2 * bound, 1.5 * bound)
                ax.set_xlabel("time $t$ [s]")
                ax.set_ylabel("wind force $d$ [N]")
                ax.set_title("Fig. 1: colored wind gusts")
                ax.legend(loc="upper center", ncols=3, frameon=False)
                plt.show()
        """),
        md(r"""
        ## The controller and the closed loop

        `IteratedRobustNMPC` solves (22) up to `max_iterations = 3` times per instant, re-linearizing along
        its own latest solution until $\|\mathbf u^{*,q} - \mathbf u^{*,q-1}\|_\infty \le \epsilon$ (Step 6 of
        Algorithm 2). Its constraints carry the paper's labels.
        """),
        QUAD_SETUP,
        code("""
            ctrl = cm.IteratedRobustNMPC(model, scenario.Q, scenario.R, horizon=3, wind_bound=scenario.wind_bound)
            print(ctrl, "| max_iterations", ctrl.max_iterations, "| tolerance", ctrl.tolerance, "rad/s")
            for label, group in ctrl.constraints.items():
                print(f"  {label!r}: {len(group)} constraint(s)")
            print(ctrl.constraints["(15)"][0])
            print(ctrl.constraints["(21)"][0])
        """),
        code("""
            n_steps = settings.steps(scenario.n_steps, 80)     # 40 s, or 8 s in fast mode
            result = simulate(ctrl, scenario, n_steps=n_steps)
            for key, value in result.summary().items():
                print(f"  {key:<22} {value:.4g}")
        """),
        md(r"""
        ## Fig. 2(a): position

        The reference is the piecewise-linear path described above (the forward speed, 0.3 m/s, is our
        choice: see `scenario.values`). Footnote 5 of the paper: $n$ points north, $e$ east, $h = -z$ up.
        The plant has no ground contact: after touchdown the vehicle is held at $h \approx 0$ by the
        controller alone, against the vertical gusts.
        """),
        code("""
            with plotting.style():
                fig, axes = plt.subplots(3, 1, sharex=True, figsize=(8, 6.5))
                plotting.plot_positions(axes, result)
                axes[0].legend(loc="upper left")
                fig.suptitle("Fig. 2(a): position, iterated robust NMPC, N = 3")
                plt.show()
        """),
        md(r"""
        ## Fig. 2(b): rotor speeds

        The paper notes that the four inputs vary alike in shape and magnitude, which keeps the vehicle
        level, and that they are physically realizable. The set $\mathcal U$ (not given in the paper) is
        $0 \le \Omega_i \le 1.6\,\bar\Omega$ with the hover speed $\bar\Omega = \sqrt{mg/4b}$.
        """),
        code("""
            quad = model.model
            print(f"hover speed {quad.hover_speed:.2f} rad/s, U = [{quad.input_lower[0]:.1f}, {quad.input_upper[0]:.1f}] rad/s")
            print(f"applied rotor speeds between {result.u.min():.1f} and {result.u.max():.1f} rad/s")
            with plotting.style():
                fig, ax = plt.subplots(figsize=(8, 4))
                plotting.plot_rotor_speeds(ax, result)
                ax.legend(loc="upper right", ncols=5, fontsize=9)
                ax.set_title("Fig. 2(b): rotor speeds")
                plt.show()
        """),
        md(r"""
        ## Fig. 2(c): the cost and its bound

        $\mathcal J(k)$ stays below $\mathcal J_0(k)$ at every step: that is (15). The right panel shows the
        same for the worst-case costs of (21); Remark 4 calls $\mathcal J_0^\Delta$ a *relaxed* upper bound.
        """),
        code("""
            with plotting.style():
                fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
                plotting.plot_costs(ax1, result)
                ax1.legend(loc="upper right", fontsize=8)
                ax1.set_title(r"Fig. 2(c): $\\mathcal{J}(k)$ and $\\mathcal{J}_0(k)$")
                ax2.plot(result.t, result.J0_delta, color="0.2", linestyle=(0, (4, 2)), linewidth=1.4,
                         label=r"$\\mathcal{J}_0^\\Delta(k)$")
                ax2.plot(result.t, result.J_delta, **plotting.algorithm_style("iterated", label=r"$\\mathcal{J}^\\Delta(k)$"))
                ax2.set_yscale("log")
                ax2.set_xlabel("time $t$ [s]")
                ax2.set_ylabel("worst-case cost [-]")
                ax2.set_title("worst-case costs of (21)")
                ax2.legend(loc="upper right", fontsize=9)
                plt.show()
            print("max J / J0 =", np.max(result.J / result.J0))
            print("steps with (15) active:", sum("(15)" in a for a in result.active),
                  "| with (21) active:", sum("(21)" in a for a in result.active), "of", result.n_steps)
        """),
        md(r"""
        ## Fig. 2(d): position errors for larger horizons

        The paper's claim: $N = 3$ "corresponds to the shortest horizon possible" and larger horizons change
        little. Same controller, same wind, $N = 5$ and $N = 10$; does the claim hold here?
        """),
        code("""
            runs = {3: result}
            for N in (5, 10):
                longer = cm.IteratedRobustNMPC(model, scenario.Q, scenario.R, horizon=N, wind_bound=scenario.wind_bound)
                runs[N] = simulate(longer, scenario, n_steps=n_steps)

            print(f"{'N':>3} {'RMS n':>7} {'RMS e':>7} {'RMS h':>7} {'max |p - p_ref|':>16} {'median step':>12} {'fallbacks':>9}")
            for N, r in runs.items():
                rms = np.sqrt(np.mean((r.x[:-1, :3] - r.x_ref[:, :3]) ** 2, axis=0))
                s = r.summary()
                print(f"{N:3d} {rms[0]:7.3f} {rms[1]:7.3f} {rms[2]:7.3f} {s['max_position_error']:14.3f} m "
                      f"{1e3 * s['solve_time_median']:9.1f} ms {s['fallback_count']:9d}")

            with plotting.style():
                fig, ax = plt.subplots(figsize=(8, 4))
                for N, r in runs.items():
                    plotting.plot_position_errors(ax, r, **plotting.horizon_style(N))
                ax.legend(loc="upper left")
                ax.set_title("Fig. 2(d): position error, iterated robust NMPC")
                plt.show()
        """),
        code("""
            touchdown = int(round(scenario.values["touchdown_time"][0] / scenario.Ts))
            assert result.completed and result.fallback_count == 0
            assert np.all(result.J <= result.J0 * (1 + 1e-6) + 1e-8)                 # (15)
            assert np.all(result.J_delta <= result.J0_delta * (1 + 1e-6) + 1e-8)     # (21)
            assert result.summary()["max_position_error"] < 1.5
            if result.n_steps > touchdown:
                assert abs(result.x[touchdown, 2]) <= 0.05, "on the ground at touchdown"
            assert all(r.completed for r in runs.values())
        """),
        md(r"""
        ## Questions

        1. $\mathcal J_0(k)$ is the cost of the warm start (16). Why is it always *attainable* by the
           problem (22) at the first inner iteration, and what does that imply for the multiplier of (15)?
           (Lesson 6 measures it.)
        2. In Fig. 2(b) the four rotor speeds move together most of the time. Which combination of
           $\Omega_i^2$ changes the height, and which ones tilt the vehicle to move north or to reject an
           east gust? Read them off the rows of (45).
        3. In Fig. 2(d), compare the error of each axis across horizons with its weight in (23). Which axis
           profits from a longer horizon, and which one does not? Why might a longer horizon not help when
           the disturbance estimate is "the last measured wind, held over the horizon" (footnote 1)?
        """),
    ]


# =============================================================================================
# 04: Sec. 5.2, Figs. 3-4
# =============================================================================================


def lesson_04() -> list[Cell]:
    return [
        md(r"""
        # Lesson 4: spiral descent with controlled yaw (Sec. 5.2, Figs. 3 and 4)

        The second maneuver: a spiral descent during which the yaw is controlled "in such a way that the
        quadcopter x-axis is always aligned with the circumference radius", so the vehicle always looks at
        the centre of the spiral (think of a camera inspecting a tower). The controller is again the
        iterated robust NMPC with $N = 3$ and $T_s = 0.1$ s, now with

        $$Q = \mathrm{diag}(100, 1, 100, 10, 0, 10, 0, 10, 0, 10, 0, 10), \qquad
          R = \mathrm{diag}(0.1, 0.1, 0.1, 0.1). \tag{24}$$

        The paper gives the shape of the maneuver only. The package's choices (radius, rates, the hover
        before the spiral, the wind) are in `scenario.values`, and one departure from (24) is documented
        in `spiral_descent`: $Q_{\psi\psi} = 10$ instead of 0, because a cost that does not see $\psi$ does
        not control the yaw. The yaw reference points the body $x$-axis at the centre,
        $\psi^{\mathrm{ref}} = \operatorname{atan2}(e_c - e, n_c - n)$, and the reference body velocities are
        the path velocity rotated by $-\psi$. The package's Figs. 3 and 4 (`contractive_mpc.figures.fig3_spiral_data`,
        `fig4_spiral_data`) come from the same run.
        """),
        IMPORTS,
        code("""
            from contractive_mpc.scenarios import spiral_descent

            scenario = spiral_descent(seed=0)
            print(scenario.caption())
            print("\\nvalues the paper does not give (scenario.values):")
            for key, (value, unit) in scenario.values.items():
                print(f"  {key:<24} {value:g} {unit}")
            print("diag Q =", np.diag(scenario.Q))
        """),
        QUAD_SETUP,
        code("""
            ctrl = cm.IteratedRobustNMPC(model, scenario.Q, scenario.R, horizon=3, wind_bound=scenario.wind_bound)
            n_steps = settings.steps(scenario.n_steps, 200)     # 65 s, or 20 s in fast mode
            result = simulate(ctrl, scenario, n_steps=n_steps)
            for key, value in result.summary().items():
                print(f"  {key:<22} {value:.4g}")
        """),
        md(r"""
        ## Fig. 3: the path in 3-D

        The axes are a map (east to the right, north up the page, altitude up), the arrows the body
        $x$-axis every 4 s. Grey: after touchdown. The plant has no ground contact, so after touchdown the
        controller keeps "hovering" at $h \approx 0$ and the wind can still push the vehicle sideways.
        """),
        code("""
            touchdown = int(round(scenario.values["touchdown_time"][0] / scenario.Ts))
            with plotting.style():
                fig = plt.figure(figsize=(11, 5))
                ax3d = fig.add_subplot(1, 2, 1, projection="3d")
                plotting.plot_path(ax3d, result, heading_every=40, touchdown_index=touchdown)
                ax3d.set_title("Fig. 3: spiral descent")
                ax_top = fig.add_subplot(1, 2, 2)
                plotting.plot_path(ax_top, result, heading_every=40, touchdown_index=touchdown)
                centre = (scenario.values["spiral_centre_east"][0], scenario.values["spiral_centre_north"][0])
                ax_top.plot(*centre, "k+", markersize=12, label="centre")
                ax_top.set_title("seen from above")
                ax_top.legend(loc="upper left", fontsize=8)
                plt.show()
        """),
        md(r"""
        ## The heading

        Does the vehicle look at the centre? Compare the yaw with its reference, and with the bearing of
        the centre seen from where the vehicle actually *is* (which is what a camera would care about).
        """),
        code("""
            K = result.n_steps
            n, e, psi = result.x[:K, 0], result.x[:K, 1], result.x[:K, 8]
            c_n, c_e = scenario.values["spiral_centre_north"][0], scenario.values["spiral_centre_east"][0]
            bearing = np.unwrap(np.arctan2(c_e - e, c_n - n))
            bearing += 2 * np.pi * np.round((psi[0] - bearing[0]) / (2 * np.pi))

            def wrap(angle):
                return (angle + np.pi) % (2 * np.pi) - np.pi

            heading_error = wrap(psi - result.x_ref[:, 8])
            look_error = wrap(psi - bearing)
            t_start = scenario.values["spiral_start_time"][0]
            on_spiral = (result.t >= t_start) & (result.t < scenario.values["touchdown_time"][0])
            if on_spiral.any():
                print(f"on the spiral: max |psi - psi_ref| = {np.abs(heading_error[on_spiral]).max():.4f} rad, "
                      f"max |psi - bearing of the centre| = {np.abs(look_error[on_spiral]).max():.4f} rad")

            with plotting.style():
                fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(8, 5.5))
                ax1.plot(result.t, result.x_ref[:, 8], **plotting.REFERENCE_STYLE)
                ax1.plot(result.t, psi, **plotting.algorithm_style("iterated", label=r"$\\psi$"))
                ax1.set_ylabel(r"yaw $\\psi$ [rad]")
                ax1.legend(loc="upper left")
                ax2.plot(result.t, heading_error, **plotting.algorithm_style("iterated", label=r"$\\psi - \\psi^{ref}$"))
                ax2.plot(result.t, look_error, color="0.3", linestyle="--", linewidth=1.2, label=r"$\\psi$ - bearing of the centre")
                ax2.set_ylabel("angle error [rad]")
                ax2.set_xlabel("time $t$ [s]")
                ax2.legend(loc="upper left", fontsize=9)
                plt.show()
        """),
        md(r"""
        ## Fig. 4(a): rotor speeds, Fig. 4(b): cost and bound

        The paper observes that opposite propellers vary alike and that the inputs stay nearly constant
        during the descent, and that $\mathcal J(k)$ is nearly constant on the spiral and tends to zero
        on the ground.
        """),
        code("""
            with plotting.style():
                fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.2))
                plotting.plot_rotor_speeds(ax1, result)
                ax1.legend(loc="upper right", ncols=3, fontsize=8)
                ax1.set_title("Fig. 4(a): rotor speeds")
                plotting.plot_costs(ax2, result)
                ax2.legend(loc="upper right", fontsize=8)
                ax2.set_title(r"Fig. 4(b): $\\mathcal{J}(k)$ and $\\mathcal{J}_0(k)$")
                for ax in (ax1, ax2):
                    ax.axvline(t_start, color="0.5", linewidth=0.8, linestyle=":")
                plt.show()
            rms_axes = np.sqrt(np.mean((result.x[:K, :3] - result.x_ref[:, :3])[result.t < scenario.values["touchdown_time"][0]] ** 2, axis=0))
            print("RMS error before touchdown, (n, e, h) =", rms_axes.round(3), "m")
            u = result.u
            print("mean |Omega_0 - Omega_2| =", np.mean(np.abs(u[:, 0] - u[:, 2])).round(3),
                  "rad/s;  mean |Omega_0 - Omega_1| =", np.mean(np.abs(u[:, 0] - u[:, 1])).round(3), "rad/s")
        """),
        code("""
            assert result.completed and result.fallback_count == 0
            assert np.all(result.J <= result.J0 * (1 + 1e-6) + 1e-8)                 # (15)
            assert np.all(result.J_delta <= result.J0_delta * (1 + 1e-6) + 1e-8)     # (21)
            flying = result.t < scenario.values["touchdown_time"][0]
            rms_flying = np.sqrt(np.mean(result.position_error[flying] ** 2))
            print(f"before touchdown: RMS position error {rms_flying:.3f} m, max {result.position_error[flying].max():.3f} m")
            assert rms_flying < 0.5 and result.position_error[flying].max() < 1.5
            if on_spiral.any():
                assert np.abs(heading_error[on_spiral]).max() < 0.2
            if result.n_steps > touchdown:
                assert abs(result.x[touchdown, 2]) <= 0.05, "on the ground at touchdown"
        """),
        md(r"""
        ## Questions

        1. The yaw rate on the spiral is constant, $r = 2\pi/40$ rad/s. Which rotor pairs must differ to
           hold a yaw rate against the drag term $k\rho A r / I_z$ of (45), and how large is that difference?
           Compare it with `mean |Omega_0 - Omega_2|` and `mean |Omega_0 - Omega_1|` above: what are the
           rotor differences of Fig. 4(a) mostly doing?
        2. With $Q_{\psi\psi} = 0$, as printed in (24), what would the controller do with the yaw? Try it:
           `dataclasses.replace(scenario, Q=...)` gives a variant of the scenario.
        3. On a circle north and east play symmetric roles, yet the printed RMS error of $e$ is much larger
           than that of $n$. Find the reason in (24). The heading error and the error to the bearing of the
           centre differ for the same reason: when can the vehicle have $\psi = \psi^{\mathrm{ref}}$ and still
           not look at the centre? Which weights would you choose for this maneuver?
        """),
    ]


# =============================================================================================
# 05: Sec. 5.3, Fig. 5
# =============================================================================================


def lesson_05() -> list[Cell]:
    return [
        md(r"""
        # Lesson 5: iterated robust NMPC against plain NMPC (Sec. 5.3, Fig. 5)

        Sec. 5.3 compares the iterated robust NMPC with "classical" NMPC on the maneuver of Sec. 5.1 and
        reports: with the same $N$ and without the contractive constraints the position errors grow; to
        match the iterated robust NMPC the classical one needs a larger $N$, hence more computation; the
        proposed algorithm needs at most three inner iterations.

        Here the classical controller is the package's plain NMPC, problem (14) with Algorithm 1: the same
        successive linearization (exact Jacobians along the nonlinear prediction of the warm start), one
        convex problem per instant, no contractive constraints and no inner iterations. Every run flies
        the same seed-0 wind. (The package's Fig. 5, `contractive_mpc.figures.fig5_comparison_data`, picks
        the plain horizon that matches the iterated controller's error; here we look at a few.)
        """),
        IMPORTS,
        code("""
            from contractive_mpc.scenarios import climb_forward_land

            scenario = climb_forward_land(seed=0)
            model = cm.DiscreteModel(cm.Quadcopter())
            n_steps = settings.steps(scenario.n_steps, 80)

            configs = [("iterated", 3), ("plain", 3), ("plain", 5), ("plain", 10)]
            runs = {}
            for name, N in configs:
                extra = {"wind_bound": scenario.wind_bound} if name == "iterated" else {}
                ctrl = cm.ALGORITHMS[name](model, scenario.Q, scenario.R, horizon=N, **extra)
                runs[name, N] = simulate(ctrl, scenario, n_steps=n_steps)
                print(f"{name:>8} N = {N:2d}: {runs[name, N].n_steps} steps, error: {runs[name, N].error or 'none'}")
        """),
        md(r"""
        ## Fig. 5: position errors

        The Euclidean error $\|p(k) - p^{\mathrm{ref}}(k)\|$ of each run, and its RMS value per axis.
        """),
        code("""
            def style(name, N):
                if name == "iterated":
                    return plotting.algorithm_style("iterated", label=f"iterated robust NMPC, N = {N}", linewidth=2.4)
                if N == 3:
                    return plotting.algorithm_style("plain", label="plain NMPC (14), N = 3")
                return plotting.horizon_style(N, label=f"plain NMPC (14), N = {N}")

            with plotting.style():
                fig, ax = plt.subplots(figsize=(8, 4))
                for (name, N), r in runs.items():
                    plotting.plot_position_errors(ax, r, **style(name, N))
                ax.legend(loc="upper left", fontsize=9)
                ax.set_title("Fig. 5: position error, Sec. 5.1 maneuver")
                plt.show()

            print(f"{'controller':<22} {'RMS n':>6} {'RMS e':>6} {'RMS h':>6} {'RMS |p|':>8} {'max |p|':>8}")
            rms_total = {}
            for (name, N), r in runs.items():
                rms = np.sqrt(np.mean((r.x[:-1, :3] - r.x_ref[:, :3]) ** 2, axis=0))
                s = r.summary()
                rms_total[name, N] = s["rms_position_error"]
                print(f"{name + ', N = ' + str(N):<22} {rms[0]:6.3f} {rms[1]:6.3f} {rms[2]:6.3f} "
                      f"{s['rms_position_error']:8.3f} {s['max_position_error']:8.3f}")
            ratio = rms_total["plain", 3] / rms_total["iterated", 3]
            print(f"\\nRMS error of plain N = 3 / iterated robust N = 3: {ratio:.2f}")
        """),
        md(r"""
        ## Computation per step

        `result.solve_time[k]` is the wall time of the whole control step $k$ (linearization, solves,
        bookkeeping), measured inside the controller. The first step also builds cvxpy's compiled problem
        data, so it is left out of the statistics.
        """),
        code("""
            print(f"{'controller':<22} {'median':>8} {'p95':>8} {'max':>8} {'iterations':>10} {'per solve':>10}")
            median = {}
            for (name, N), r in runs.items():
                times = 1e3 * r.solve_time[1:]
                per_solve = 1e3 * np.median(r.solve_time[1:] / r.iterations[1:])
                median[name, N] = np.median(times)
                print(f"{name + ', N = ' + str(N):<22} {np.median(times):6.2f}ms {np.percentile(times, 95):6.2f}ms "
                      f"{times.max():6.1f}ms {r.iterations.mean():10.2f} {per_solve:8.2f}ms")

            with plotting.style():
                fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
                labels = [f"{name}\\nN = {N}" for name, N in runs]
                ax1.boxplot([1e3 * r.solve_time[1:] for r in runs.values()], showfliers=False)
                ax1.set_xticks(range(1, len(labels) + 1), labels=labels)
                ax1.set_ylabel("time per control step [ms]")
                ax1.set_title("computation per step")
                for (name, N), r in runs.items():
                    ax2.plot(1e3 * np.median(r.solve_time[1:]), rms_total[name, N], "o", markersize=9,
                             color=style(name, N)["color"], label=f"{name}, N = {N}")
                ax2.set_xlabel("median time per step [ms]")
                ax2.set_ylabel("RMS position error [m]")
                ax2.set_title("error against computation")
                ax2.legend(fontsize=9)
                plt.show()
        """),
        md(r"""
        ## Reading the numbers

        The paper does not describe its classical NMPC [28] in enough detail to rebuild it, so "plain NMPC"
        here is a strong version of it: it already linearizes along the nonlinear prediction of its
        warm start with exact derivatives, and it uses the same stabilizing terminal weight. The ratio
        printed under Fig. 5 is what the contractive constraints and the inner iterations add on top of
        that on this maneuver, and the timing table is what they cost: the iterated controller solves up to
        three second-order cone programs per step instead of one quadratic program. Whether a larger $N$
        helps depends on the axis; compare the per-axis RMS columns with the weights of (23).
        """),
        code("""
            assert all(r.completed and r.fallback_count == 0 for r in runs.values())
            assert all(rms_total[key] < 1.0 for key in runs)
            assert runs["iterated", 3].iterations.mean() > 1.0          # it does iterate
            assert median["iterated", 3] > median["plain", 3]           # ... and pays for it
        """),
        md(r"""
        ## Questions

        1. Per solve (last column of the timing table), how does a second-order cone program with (15) and
           (21) compare with the quadratic program (14)? Where does the rest of the time per step go?
        2. The paper needed a larger $N$ for classical NMPC to match its algorithm. Which ingredient of the
           package's plain NMPC might make that unnecessary here? Try `PlainNMPC(..., terminal=...)` with a
           weak terminal weight (lesson 2) and compare again.
        3. Remark 2 argues that guaranteed stability lets $N$ shrink. Run plain and iterated robust NMPC at
           $N = 2$ (below the "number of unstable modes plus one" of Sec. 5.1). What happens?
        """),
    ]


# =============================================================================================
# 06: where the contractive constraints bind
# =============================================================================================

RECORDER = code("""
    class Recorder:
        \"\"\"A controller for simulate() that wraps another and logs every step.

        It follows the Controller protocol (model, horizon, name, reset, solve). After each solve it
        keeps the inputs of the step, the warm start u^0 (16) the controller started from, the result
        and the dual values of the labelled constraints.
        \"\"\"

        def __init__(self, ctrl, labels=()):
            self.ctrl, self.labels = ctrl, tuple(labels)
            self.model, self.horizon, self.name = ctrl.model, ctrl.horizon, ctrl.name
            self.log = []

        def reset(self):
            self.ctrl.reset()
            self.log = []

        def solve(self, x, x_ref, u_ref, d):
            u0 = self.ctrl.warm_start(u_ref)
            res = self.ctrl.solve(x, x_ref, u_ref, d)
            duals = {}
            for label in self.labels:
                value = self.ctrl.dual(label)
                duals[label] = np.nan if value is None else float(np.max(value))
            self.log.append({"x": x.copy(), "x_ref": x_ref, "u_ref": u_ref, "d": d, "u0": u0, "result": res,
                             "dual": duals})
            return res
""")


def lesson_06() -> list[Cell]:
    return [
        md(r"""
        # Lesson 6: when does a contractive constraint bind?

        Sec. 2 adds to (14) the contractive constraint

        $$\mathcal J(k) \le \mathcal J_0(k), \tag{15}$$

        where $\mathcal J_0(k)$ is the cost (12) of the warm start
        $\mathbf u^0_k = [u^*_{k|k-1}, \dots, u^*_{k+N-2|k-1}, 0]^T$ (16), and Sec. 5.1 reports that "this
        constraint is never active". The reason is built into Algorithm 1: the LTV model (9) is linearized
        along the prediction of $\mathbf u^0_k$ itself, so the decision $\tilde{\mathbf u} = 0$ reproduces that
        prediction exactly and costs exactly $\mathcal J_0(k)$. The optimum of (14) is therefore never worse
        than $\mathcal J_0(k)$, (15) cannot cut it off, and by complementary slackness,
        $\lambda_{15}\,(\mathcal J^* - \mathcal J_0) = 0$ with $\mathcal J^* < \mathcal J_0$, its multiplier is
        zero (`contractive_mpc/algorithms/contractive.py`).

        This lesson measures that along a run, then finds where a contractive constraint *does* bind: the
        robust constraint (21) of the tube and iterated problems.
        """),
        IMPORTS,
        code("""
            from contractive_mpc.scenarios import climb_forward_land

            scenario = climb_forward_land(seed=0)
            model = cm.DiscreteModel(cm.Quadcopter())
            Q, R = scenario.Q, scenario.R
            n_steps = settings.steps(400, 100)
        """),
        md(r"""
        `simulate` logs which inequality constraints were active at each step (`result.active`, a
        multiplier above the package's threshold `ACTIVE_DUAL_TOL`), but not the multipliers themselves.
        A controller is anything with `model`, `horizon`, `name`, `reset()` and `solve(...)`, so a thin
        wrapper can log them.
        """),
        RECORDER,
        code("""
            from contractive_mpc.algorithms.plain import ACTIVE_DUAL_TOL

            contractive = Recorder(cm.ContractiveNMPC(model, Q, R, horizon=3), labels=["(15)"])
            res_c = simulate(contractive, scenario, n_steps=n_steps)
            dual_15 = np.array([entry["dual"]["(15)"] for entry in contractive.log])
            steps_15 = sum("(15)" in a for a in res_c.active)
            print(f"contractive NMPC (17): (15) active at {steps_15} of {res_c.n_steps} steps")
            print(f"largest multiplier of (15): {np.nanmax(dual_15):.2e}   (threshold for 'active': {ACTIVE_DUAL_TOL:g})")
            print(f"smallest margin J0 - J: {np.min(res_c.J0 - res_c.J):.3e}")

            with plotting.style():
                fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
                ax1.semilogy(res_c.t, res_c.J0 - res_c.J, **plotting.algorithm_style("contractive", label=r"$\\mathcal{J}_0 - \\mathcal{J}$"))
                ax1.set_xlabel("time $t$ [s]")
                ax1.set_title("margin of (15)")
                ax1.legend()
                ax2.semilogy(res_c.t, np.abs(dual_15) + 1e-16, **plotting.algorithm_style("contractive", label=r"$\\lambda_{15}$"))
                ax2.axhline(ACTIVE_DUAL_TOL, color="0.4", linestyle=":", label="ACTIVE_DUAL_TOL")
                ax2.set_xlabel("time $t$ [s]")
                ax2.set_title("multiplier of (15)")
                ax2.legend()
                plt.show()
        """),
        md(r"""
        The multiplier is at the level of the interior-point solver's tolerance: zero. The margin
        $\mathcal J_0 - \mathcal J$ is strictly positive: every step improves on its warm start.

        ## The robust constraint (21)

        The tube problem (22) adds $\mathcal J^\Delta(k) \le \mathcal J^\Delta_0(k)$ (21), where
        $\mathcal J^\Delta$ is the cost of the worst trajectory in the outer tube of half-widths $w_i$
        (lesson 7). The package bounds it stage by stage with the triangle inequality
        (`contractive_mpc/algorithms/tube.py`):

        $$\mathcal J^\Delta = \sum_{i=0}^{N-1}\Big(\|L_Q(\hat x_i - x^{\mathrm{ref}}_i)\| + \|L_Q w_i\|\Big)^2
            + \sum_{i=0}^{N-1}\|L_R(u_i - u^{\mathrm{ref}}_i)\|^2
            + \Big(\|L_P(\hat x_N - x^{\mathrm{ref}}_N)\| + \|L_P w_N\|\Big)^2 .$$

        Expanding a square gives $\mathcal J$, constants, and the cross terms $2\|L_Q \tilde x_i\|\,\|L_Q w_i\|$: a stage's
        error counts in proportion to how wide the tube is there. $\mathcal J^\Delta$ is a *different*
        objective from $\mathcal J$. The minimizer of $\mathcal J$ may trade a smaller error at one stage
        for a larger one at a stage where the tube is wide, and raise $\mathcal J^\Delta$ above its value at
        the warm start. Then (21) cuts it off. It never makes the problem infeasible at the first pass:
        $\tilde{\mathbf u} = 0$ still gives $\mathcal J^\Delta = \mathcal J^\Delta_0$ (Remark 5).
        """),
        code("""
            tube = Recorder(cm.TubeRobustNMPC(model, Q, R, horizon=3, wind_bound=scenario.wind_bound),
                            labels=["(15)", "(21)"])
            res_t = simulate(tube, scenario, n_steps=n_steps)
            iterated_ctrl = cm.IteratedRobustNMPC(model, Q, R, horizon=3, wind_bound=scenario.wind_bound)
            res_i = simulate(iterated_ctrl, scenario, n_steps=n_steps)
            for label, r in (("tube-robust (22)", res_t), ("iterated robust (Alg. 2)", res_i)):
                a15 = sum("(15)" in a for a in r.active)
                a21 = sum("(21)" in a for a in r.active)
                print(f"{label:<25}: (15) active at {a15:3d}, (21) active at {a21:3d} of {r.n_steps} steps")
            active_21 = [k for k, a in enumerate(res_t.active) if "(21)" in a]
            print("tube run, steps with (21) active:", active_21)

            dual_21 = np.array([entry["dual"]["(21)"] for entry in tube.log])
            with plotting.style():
                fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
                ax1.semilogy(res_t.t, np.abs(dual_21) + 1e-16, **plotting.algorithm_style("tube", label=r"$\\lambda_{21}$"))
                ax1.semilogy(res_t.t[active_21], np.abs(dual_21[active_21]), "o", color="black", label="active")
                ax1.axhline(ACTIVE_DUAL_TOL, color="0.4", linestyle=":", label="ACTIVE_DUAL_TOL")
                ax1.set_xlabel("time $t$ [s]")
                ax1.set_title("multiplier of (21), tube-robust NMPC")
                ax1.legend(fontsize=9)
                ax2.semilogy(res_t.t, res_t.J0_delta - res_t.J_delta + 1e-12, **plotting.algorithm_style("tube", label=r"$\\mathcal{J}^\\Delta_0 - \\mathcal{J}^\\Delta$"))
                ax2.set_xlabel("time $t$ [s]")
                ax2.set_title("margin of (21)")
                ax2.legend(fontsize=9)
                plt.show()
        """),
        md(r"""
        ### One active step, taken apart

        Take the first step at which (21) was active and solve problem (17), the same problem *without*
        (21), from the same state and the same warm start. `iterate(..., max_iterations=1, u_init=u0)`
        is exactly one solve from a given $\mathbf u^0$. Then evaluate the worst-case cost of its solution
        on the same tube.
        """),
        code("""
            k = active_21[0] if active_21 else int(np.argmax(dual_21))
            entry = tube.log[k]
            x, x_ref, u_ref, d, u0 = entry["x"], entry["x_ref"], entry["u_ref"], entry["d"], entry["u0"]
            with_21 = entry["result"]

            without_21 = cm.iterate(cm.ContractiveNMPC(model, Q, R, horizon=3), x, x_ref, u_ref, d,
                                    max_iterations=1, u_init=u0)
            lin = cm.linearize_rollout(model, x, u0, d)           # the linearization both problems used
            width = tube.ctrl.tube(lin)                            # outer tube half-widths along it
            J_delta_without = tube.ctrl.worst_case_cost(without_21.x, without_21.u, x_ref, u_ref, width)

            print(f"step k = {k} (t = {k * scenario.Ts:.1f} s), multiplier of (21) {entry['dual']['(21)']:.3g}")
            print(f"{'':>16} {'J':>10} {'J0':>10} {'J_delta':>10} {'J0_delta':>10}")
            print(f"{'(22), with (21)':>16} {with_21.J:10.4f} {with_21.J0:10.4f} {with_21.J_delta:10.4f} {with_21.J0_delta:10.4f}")
            print(f"{'(17), without':>16} {without_21.J:10.4f} {without_21.J0:10.4f} {J_delta_without:10.4f} {with_21.J0_delta:10.4f}")
            print("max |u*(22) - u*(17)| =", np.abs(with_21.u - without_21.u).max().round(4), "rad/s")
        """),
        md(r"""
        Problem (17) finds a slightly lower $\mathcal J$, but its worst-case cost exceeds
        $\mathcal J^\Delta_0$: (21) is what keeps the robust problem from taking it.

        ### And (15) in the iterated problem

        In Algorithm 2 the bounds $\mathcal J_0(k)$ and $\mathcal J_0^\Delta(k)$ are those of the time instant,
        computed once from $\mathbf u^0_k$, while the model of iteration $q \ge 1$ is re-linearized along
        $\mathbf u^{*,q-1}$. Then $\tilde{\mathbf u} = 0$ no longer costs $\mathcal J_0(k)$ and (15) *can* bind
        or even become infeasible (`contractive_mpc/algorithms/iterated.py`). Lesson 8 looks at the inner
        iterations one by one.
        """),
        code("""
            assert res_c.completed and res_t.completed and res_i.completed
            assert steps_15 == 0 and np.nanmax(dual_15) < ACTIVE_DUAL_TOL       # Sec. 5.1: "never active"
            assert np.all(res_c.J <= res_c.J0 * (1 + 1e-6) + 1e-8)
            assert len(active_21) > 0                                           # (21) binds somewhere
            assert J_delta_without > with_21.J0_delta * (1 + 1e-9)             # ... and there it cuts (17) off
            assert with_21.J_delta <= with_21.J0_delta * (1 + 1e-6) + 1e-8
        """),
        md(r"""
        ## Questions

        1. In the nominal problem the multiplier of (15) is zero because $\tilde{\mathbf u} = 0$ is feasible
           with cost $\mathcal J_0(k)$. Suppose the bound were instead the previous optimal cost
           $\mathcal J^*(k-1)$, the chain (18) of Remark 1. Could (15) then be active, and when? What would
           happen after a strong gust?
        2. (21) weighs each stage by its tube width $\|L_Q w_i\|$. Which stages have the widest tube, and
           what does the constraint therefore discourage the controller from doing?
        3. The multiplier of (21) is a price: the decrease of $\mathcal J^*$ per unit increase of
           $\mathcal J_0^\Delta$. From the numbers at step $k$, how much would $\mathcal J^*$ fall if
           $\mathcal J_0^\Delta$ were 1 % larger? Compare with $\mathcal J(17) - \mathcal J(22)$, and relate
           both to Remark 4, which calls $\mathcal J_0^\Delta$ "a relaxed upper bound".
        """),
    ]


# =============================================================================================
# 07: the outer tube against Monte Carlo
# =============================================================================================


def lesson_07() -> list[Cell]:
    return [
        md(r"""
        # Lesson 7: the outer bounding tube against Monte Carlo trajectories

        Sec. 3 writes the nonlinear system as the LTV model plus the second-order Taylor remainder,

        $$\tilde x_{k+1|k} = A_{k|k}\tilde x_{k|k} + B_{k|k}\tilde u_{k|k} + R_1(\tilde x_k, \tilde u_k, \tilde d_k), \tag{20}$$

        and proposes to maximize $R_1$ to obtain the worst trajectory $\mathbf x^\Delta_k$ and an outer tube
        that "contains all the system state trajectories". The paper leaves the maximization open
        (footnote 4). The package (`contractive_mpc/algorithms/tube.py`) bounds the deviation
        $e_i = x_i - x^r_i$ of the nonlinear trajectory from the linearization trajectory, for every
        disturbance in the box $|d - \hat d| \le \rho_d$, by the recursion (element-wise absolute values)

        $$w_{i+1} = |A_i|\,w_i + |B_{d,i}|\,\rho_d + r(w_i, \rho_d), \qquad w_0 = 0,$$

        where $r$ bounds $|R_1|$ with a sampled supremum of the Hessians of $F$ over the flight envelope
        (`RemainderBound` in `contractive_mpc/linearization.py`), and $\rho_d = b + |\hat d|$ since the true
        wind is anywhere in $[-b, b]$ with $b = 1$ N. Here we test the claim: simulate the nonlinear plant
        under many random admissible winds and count how many trajectories leave the tube.
        """),
        IMPORTS,
        code("""
            from contractive_mpc.scenarios import climb_forward_land

            scenario = climb_forward_land(seed=0)
            model = cm.DiscreteModel(cm.Quadcopter())
            Q, R, b = scenario.Q, scenario.R, scenario.wind_bound
            N = 3

            # A state from a closed-loop run: the last state of the run, climbing (and moving north at full length).
            run = simulate(cm.IteratedRobustNMPC(model, Q, R, horizon=N, wind_bound=b), scenario,
                           n_steps=settings.steps(150, 60))
            k = run.n_steps
            x_k = run.x[k]
            x_ref, u_ref = scenario.reference(scenario.Ts * (k + np.arange(N + 1)))
            u_ref = u_ref[:N]
            d_hat = np.tile(run.wind[k - 1], (N, 1))        # footnote 1: the last measured wind, held
            print(f"t = {k * scenario.Ts:.1f} s, position {x_k[:3]}, velocity {x_k[3:6]}")
            print("wind estimate d^ =", d_hat[0])
        """),
        md(r"""
        The tube is taken along a linearization trajectory: here the nominal prediction of the tube
        controller's plan at $x_k$, `linearize_rollout(model, x_k, u, d_hat)`, with `ctrl.tube(lin)` giving
        the half-widths $w_i$, shape $(N+1, n_x)$.
        """),
        code("""
            ctrl = cm.TubeRobustNMPC(model, Q, R, horizon=N, wind_bound=b)
            plan = ctrl.solve(x_k, x_ref, u_ref, d_hat)
            lin = cm.linearize_rollout(model, x_k, plan.u, d_hat)
            width = ctrl.tube(lin)
            names = model.model.state_names
            print("half-widths w_i of the states that move (rows i = 0..N):")
            moving = [j for j in range(model.nx) if width[:, j].max() > 0]
            print("  " + "".join(f"{names[j]:>9}" for j in moving))
            for i in range(N + 1):
                print(f"{i} " + "".join(f"{width[i, j]:9.4f}" for j in moving))
            rho_d = b + np.abs(lin.d)
            assert np.allclose(width, cm.algorithms.outer_tube(lin, ctrl.remainder, rho_d))   # the recursion above
        """),
        md(r"""
        ## Monte Carlo

        200 winds drawn uniformly in the box $[-b, b]^{3}$ at every stage, and 200 drawn at its vertices
        ($\pm b$ in each component, the extreme gusts), each pushed through the nonlinear map $F$ with
        `model.rollout` under the same inputs.
        """),
        code("""
            rng = np.random.default_rng(0)
            n_mc = 200
            winds = {
                "uniform": rng.uniform(-b, b, size=(n_mc, N, 3)),
                "vertices": b * rng.choice([-1.0, 1.0], size=(n_mc, N, 3)),
            }
            deviation, contained = {}, {}
            for kind, ws in winds.items():
                trajs = np.array([model.rollout(x_k, plan.u, w) for w in ws])      # (n_mc, N + 1, nx)
                deviation[kind] = trajs - lin.x
                contained[kind] = np.all(np.abs(deviation[kind]) <= width + 1e-12, axis=(1, 2))
                in_envelope = np.mean([ctrl.remainder.contains(t[:-1], plan.u, w) for t, w in zip(trajs, ws, strict=True)])
                print(f"{kind:>8}: {contained[kind].mean():.1%} of the trajectories inside the tube, "
                      f"{in_envelope:.0%} inside the envelope of the remainder bound")
            worst = np.max(np.abs(np.concatenate(list(deviation.values()))), axis=0)
            with np.errstate(invalid="ignore", divide="ignore"):
                tightness = np.where(width > 0, worst / width, np.nan)
            print("largest |deviation| / half-width per state (i = 1..N):")
            print("  " + "".join(f"{names[j]:>7}" for j in moving))
            for i in range(1, N + 1):
                print(f"{i} " + "".join(f"{tightness[i, j]:7.3f}" for j in moving))
        """),
        code("""
            t_pred = (k + np.arange(N + 1)) * scenario.Ts
            panels = [(0, "north $n$"), (1, "east $e$"), (2, "altitude $h$"), (3, "$u$"), (4, "$v$"), (5, "$w$")]
            with plotting.style():
                fig, axes = plt.subplots(2, 3, figsize=(12, 6), sharex=True)
                for ax, (j, label) in zip(axes.ravel(), panels, strict=True):
                    ax.fill_between(t_pred, -width[:, j], width[:, j], color=plotting.ALGORITHM_COLORS["tube"],
                                    alpha=0.25, label="outer tube")
                    for kind, color in (("uniform", "0.45"), ("vertices", "black")):
                        ax.plot(t_pred, deviation[kind][:, :, j].T, color=color, linewidth=0.4, alpha=0.4)
                    unit = "m" if j < 3 else "m/s"
                    ax.set_title(f"{label}: deviation from $x^r$ [{unit}]", fontsize=11)
                for ax in axes[1]:
                    ax.set_xlabel("time $t$ [s]")
                axes[0, 0].legend(loc="upper left", fontsize=9)
                fig.suptitle(f"outer tube and {2 * n_mc} nonlinear trajectories (grey: uniform winds, black: vertices)")
                plt.show()
        """),
        md(r"""
        ## A longer horizon

        The recursion has no horizon limit. Over 10 steps the remainder term, quadratic in $w$, starts to
        matter; does the tube still contain the trajectories?
        """),
        code("""
            N10 = 10
            ctrl10 = cm.TubeRobustNMPC(model, Q, R, horizon=N10, wind_bound=b)
            x_ref10, u_ref10 = scenario.reference(scenario.Ts * (k + np.arange(N10 + 1)))
            d_hat10 = np.tile(run.wind[k - 1], (N10, 1))
            plan10 = ctrl10.solve(x_k, x_ref10, u_ref10[:N10], d_hat10)
            lin10 = cm.linearize_rollout(model, x_k, plan10.u, d_hat10)
            width10 = ctrl10.tube(lin10)
            ws10 = b * rng.choice([-1.0, 1.0], size=(n_mc, N10, 3))
            dev10 = np.array([model.rollout(x_k, plan10.u, w) for w in ws10]) - lin10.x
            contained10 = np.all(np.abs(dev10) <= width10 + 1e-12, axis=(1, 2))
            print(f"N = 10: {contained10.mean():.1%} inside; final half-widths n, e, h = {width10[-1, :3].round(3)} m")

            t10 = (k + np.arange(N10 + 1)) * scenario.Ts
            with plotting.style():
                fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), sharex=True)
                for ax, (j, label) in zip(axes, panels[:3], strict=True):
                    ax.fill_between(t10, -width10[:, j], width10[:, j], color=plotting.ALGORITHM_COLORS["tube"], alpha=0.25)
                    ax.plot(t10, dev10[:, :, j].T, color="black", linewidth=0.4, alpha=0.4)
                    ax.set_title(f"{label}: deviation from $x^r$ [m], N = 10", fontsize=11)
                    ax.set_xlabel("time $t$ [s]")
                plt.show()
        """),
        md(r"""
        ## The decision documented in `tube.py`: the tube bounds the disturbance, not the decision

        The recursion above has no $|B_u|\,\rho_u$ term: the tube is taken under the linearization inputs
        themselves. A tube that also covered a box $|\tilde u| \le \rho_u$ of decisions would add
        $|B_{u,i}|\,\rho_u$ at every step and, through the state-input blocks of the Hessians, a remainder
        that grows quadratically with $\rho_u$. The linearization error of the decision is instead what the
        inner iterations of Algorithm 2 remove: at their fixed point $\tilde{\mathbf u} = 0$ and the
        linearization trajectory *is* the nominal one. Compute the rejected alternative with
        $\rho_u = 20$ rad/s (a tenth of hover):
        """),
        code("""
            rho_u = np.full(model.nu, 20.0)
            w_alt = np.zeros_like(width)
            for i in range(N):
                r = ctrl.remainder.bound(np.concatenate([w_alt[i], rho_u, rho_d[i]]))
                w_alt[i + 1] = np.abs(lin.A[i]) @ w_alt[i] + np.abs(lin.B_u[i]) @ rho_u + np.abs(lin.B_d[i]) @ rho_d[i] + r
            for j in (0, 2, 6, 7, 9):
                print(f"{names[j]:>6}: half-widths with a decision box {w_alt[:, j].round(3)}  vs. without {width[:, j].round(4)}")
        """),
        code("""
            for kind in winds:
                assert contained[kind].all(), f"{kind}: {np.count_nonzero(~contained[kind])} trajectories left the tube"
            assert contained10.all()
            assert plan.status in ("optimal", "optimal_inaccurate") and not plan.fallback
        """),
        md(r"""
        ## Questions

        1. The positions and velocities of the tube are nearly tight (ratios close to 1) at $i = 1$ and
           looser later. Why is the first step tight? (Hint: how does $e_1$ depend on the wind?)
        2. The attitude rows of the tube are zero. Is that right for this model, in which the wind is a
           force at the centre of gravity? What would change with a wind *torque*?
        3. The remainder bound is a sampled supremum over an envelope (`model.model.state_envelope`). What
           happens to the guarantee when a trajectory leaves the envelope, and how would you detect it in a
           controller?
        """),
    ]


# =============================================================================================
# 08: the inner iterations of Algorithm 2
# =============================================================================================


def lesson_08() -> list[Cell]:
    return [
        md(r"""
        # Lesson 8: the inner iterations of Algorithm 2

        Linearization errors "could be large if linearization trajectories are far from the system
        operating point" (Sec. 4). Algorithm 2 therefore re-linearizes at each instant: solve (22) around
        $\mathbf u^q_k$, update $\mathbf u^{*,q}_k = \mathbf u^q_k + \tilde{\mathbf u}^{*,q}_k$, and stop when

        $$\|\mathbf u^{*,q}_k - \mathbf u^{*,q-1}_k\|_\infty \le \epsilon, \tag{Step 6}$$

        otherwise set $\mathbf u^{q+1}_k = \mathbf u^{*,q}_k$ and linearize again. Theorem 3 states that the loop
        converges to the optimal value: by the convex-combination argument of Appendix C,
        $\mathcal J^{q+1}(k) \le \mathcal J^q(k)$ (42), with $\mathcal J^q$ the cost (40) of iteration $q$.

        `contractive_mpc.iterate(ctrl, x, x_ref, u_ref, d, max_iterations=..., tolerance=...)` is the loop
        alone and runs with any problem class. It returns `iteration_steps`
        ($\|\mathbf u^{*,q} - \mathbf u^{*,q-1}\|_\infty$) and `iteration_costs` ($\mathcal J^{*,q}$). We run it
        with `PlainNMPC` (problem (14)) and `IteratedRobustNMPC` (problem (22)) at three states, with
        10 iterations at most and $\epsilon = 10^{-8}$, so that we see the convergence rather than the
        stopping rule.
        """),
        IMPORTS,
        code("""
            from contractive_mpc.scenarios import climb_forward_land

            scenario = climb_forward_land(seed=0)
            model = cm.DiscreteModel(cm.Quadcopter())
            Q, R, N = scenario.Q, scenario.R, 3
            plain = cm.PlainNMPC(model, Q, R, horizon=N)
            robust = cm.IteratedRobustNMPC(model, Q, R, horizon=N, wind_bound=scenario.wind_bound)
            print(f"IteratedRobustNMPC defaults: max_iterations = {robust.max_iterations}, tolerance = {robust.tolerance} rad/s")

            def horizon_reference(k):
                x_ref, u_ref = scenario.reference(scenario.Ts * (k + np.arange(N + 1)))
                return x_ref, u_ref[:N]
        """),
        md(r"""
        The states: (a) displaced from hover, (b) tilted and moving fast (far from linear), both with the
        hover warm start of a first instant, and (c) a state of the Sec. 5.1 closed loop at which (21) was
        active, with the warm start the loop had there. After `simulate` the controller keeps its last
        solution, so `robust.warm_start(u_ref)` is the warm start (16) of the next instant.
        """),
        code("""
            cases = {}
            x = np.zeros(12)
            x[[2, 3, 6]] = [0.5, 0.4, 0.2]                              # h, u, phi
            cases["(a) displaced"] = (x, *horizon_reference(100), np.zeros((N, 3)), None)
            x = np.zeros(12)
            x[[2, 3, 4, 6, 7, 9]] = [0.3, 0.8, -0.5, 0.25, -0.2, 0.5]   # h, u, v, phi, theta, p
            cases["(b) tilted, moving"] = (x, *horizon_reference(150), np.tile([0.5, -0.3, 0.2], (N, 1)), None)

            probe = simulate(robust, scenario, n_steps=settings.steps(60, 15))
            active = [k for k, a in enumerate(probe.active) if "(21)" in a and k > 0]
            k_c = active[0] if active else probe.n_steps // 2
            replay = simulate(robust, scenario, n_steps=k_c)            # the loop up to instant k_c
            x_ref_c, u_ref_c = horizon_reference(k_c)
            cases[f"(c) closed loop, k = {k_c}"] = (replay.x[k_c], x_ref_c, u_ref_c,
                                                    np.tile(scenario.wind[k_c - 1], (N, 1)), robust.warm_start(u_ref_c))
            print("steps of the probe run with (21) active:", active)
        """),
        code("""
            def fmt(values):
                return " ".join(f"{v:8.1e}" for v in values)

            results = {}
            for case, (x, x_ref, u_ref, d, u_init) in cases.items():
                for ctrl in (plain, robust):
                    ctrl.reset()
                    res = cm.iterate(ctrl, x, x_ref, u_ref, d, max_iterations=10, tolerance=1e-8, u_init=u_init)
                    results[case, ctrl.name] = res
                    steps = np.array(res.iteration_steps)
                    print(f"{case:<24} {ctrl.name:>8}: {res.iterations:2d} iterations, status {res.status}, "
                          f"J0 = {res.J0:.4f}, active {res.active}")
                    print(f"{'':>10} ||du||_inf     {fmt(steps)}")
                    print(f"{'':>10} ratio          {fmt(steps[1:] / steps[:-1])}")
                    print(f"{'':>10} J^q - J^(q-1)  {fmt(np.diff(res.iteration_costs))}")
        """),
        code("""
            with plotting.style():
                fig, axes = plt.subplots(2, len(cases), figsize=(13, 6.5), sharex=True)
                for col, case in enumerate(cases):
                    for name in ("plain", "iterated"):
                        res = results[case, name]
                        q = np.arange(1, res.iterations + 1)
                        kw = plotting.algorithm_style(name, marker="o", markersize=4)
                        kw["label"] = {"plain": "PlainNMPC (14)", "iterated": "IteratedRobustNMPC (22)"}[name]
                        axes[0, col].semilogy(q, res.iteration_steps, **kw)
                        axes[1, col].plot(q, res.iteration_costs, **kw)
                    axes[1, col].axhline(results[case, "plain"].J0, color="0.2", linestyle=(0, (4, 2)), linewidth=1.2,
                                         label=r"$\\mathcal{J}_0(k)$")
                    axes[0, col].set_title(case, fontsize=12)
                    axes[1, col].set_xlabel("inner iteration $q$")
                axes[0, 0].set_ylabel(r"$\\|\\mathbf{u}^{*,q} - \\mathbf{u}^{*,q-1}\\|_\\infty$ [rad/s]")
                axes[1, 0].set_ylabel(r"$\\mathcal{J}^{*,q}(k)$ (linear scale)")
                axes[0, 0].legend(fontsize=9)
                axes[1, 0].legend(fontsize=9)
                plt.show()
        """),
        md(r"""
        ## Reading the plots

        Where the two curves coincide (one hides the other), no contractive constraint is active and (22)
        has the same solution as (14) at every iteration.

        **Which $\mathcal J_0$ bounds iteration $q$.** The right-hand sides of (15) and (21) are
        $\mathcal J_0(k)$ and $\mathcal J^\Delta_0(k)$, computed once per instant from the warm start
        $\mathbf u^0_k$ and kept fixed over the iterations: Algorithm 2 never recomputes them
        (`contractive_mpc/algorithms/iterated.py`). So every accepted iterate satisfies
        $\mathcal J^{*,q}(k) \le \mathcal J_0(k)$, each measured on its own linearization. Because iteration
        $q \ge 1$ is linearized along $\mathbf u^{*,q-1}$ and not along $\mathbf u^0$, $\tilde{\mathbf u} = 0$ no
        longer costs $\mathcal J_0(k)$: (15) and (21) can be active there, or infeasible; an infeasible or
        failed iteration stops the loop and the last accepted iterate is applied, since the loop "can be
        stopped at any time" (Sec. 4).

        **Rate.** The plain iteration is successive linearization of the nonlinear program (5): at a fixed
        point $\tilde{\mathbf u} = 0$ and the LTV model is exact along the trajectory, which makes it a KKT
        point of (5). Each pass solves a problem whose Hessian is that of the cost alone (the second
        derivatives of the dynamics are missing, as in Gauss-Newton), so the steps shrink by a roughly
        constant factor: linear convergence, visible as a straight line on the log scale.

        **Theorem 3.** Compare the $\mathcal J^{*,q}$ curves with (42): where do they decrease, and where
        not? Each $\mathcal J^{*,q}$ is the optimum of a *different* convex problem (another linearization,
        and for (22) another tube), so the convex-combination argument of Appendix C, which compares
        points of one problem, does not order them.
        """),
        code("""
            for (case, name), res in results.items():
                costs, steps = np.array(res.iteration_costs), np.array(res.iteration_steps)
                assert res.status in ("optimal", "optimal_inaccurate") and not res.fallback, (case, name)
                assert np.all(costs <= res.J0 * (1 + 1e-6) + 1e-8), (case, name)      # the bound of the instant
                if name == "plain":                                                   # successive linearization converges
                    assert steps[-1] < 1e-2 * steps[0], (case, steps)
        """),
        md(r"""
        ## Questions

        1. Estimate the convergence factor of the plain iteration at each state from the ratios printed
           above. How many iterations would the package's default tolerance (printed at the top) need, and
           how does that compare with "a maximum of three iterations" in Sec. 5.3?
        2. At state (c) the robust iteration behaves differently from the plain one. Using the printed
           `J^q - J^(q-1)` and `active`, explain why, with the paragraph on which $\mathcal J_0$ bounds
           iteration $q$.
        3. Propose a variant of Algorithm 2 for which (42) does hold, for example by re-evaluating the
           bounds at every iteration. What would it cost, and what would it lose of the guarantee of
           Theorem 2?
        """),
    ]


# =============================================================================================
# 09: inside one solve: DPP, the cone program and Clarabel updated in place
# =============================================================================================


def lesson_09() -> list[Cell]:
    return [
        md(r"""
        # Lesson 9: inside one solve

        Every controller of the package builds **one** cvxpy problem at construction and changes only the
        values of its `cp.Parameter`s at each instant: the linearization $A_{k+i|k}, B_{k+i|k}$ of (11), the
        offsets of the reference, the input bounds, $\mathcal J_0(k)$. This lesson opens that loop:

        1. why the problem can be compiled once (DPP: the solver's data are an *affine* function of the
           parameters), checked numerically;
        2. what `ClarabelProgram` does with that affine map (update Clarabel's numbers in place), and that it
           gives the same answer as `Problem.solve`;
        3. how (15) $\mathcal J(k) \le \mathcal J_0(k)$ is handed to the solver: as the second-order cone
           $\|r\| \le \sqrt{\mathcal J_0}$ with $\mathcal J = \|r\|^2$, and what the literal form would cost.
        """),
        code("""
            import time

            import cvxpy as cp
            import numpy as np

            import contractive_mpc as cm
            from contractive_mpc import settings
            from contractive_mpc.algorithms.clarabel_program import ClarabelProgram
            from contractive_mpc.scenarios import climb_forward_land

            np.set_printoptions(precision=4, suppress=True, linewidth=110)
            print("fast mode:", settings.fast_mode(), "(nothing here depends on it)")
            scenario = climb_forward_land(seed=0)
            model = cm.DiscreteModel(cm.Quadcopter())
            N = 3
            x = np.zeros(12)
            x[[1, 2, 3]] = [0.2, 0.6, 0.3]        # 0.2 m east, 0.6 m up, 0.3 m/s forward: off the reference
            x_ref, u_ref = scenario.reference(scenario.Ts * (120 + np.arange(N + 1)))
            u_ref, d_hat = u_ref[:N], np.tile([0.3, 0.1, -0.2], (N, 1))

            plain = cm.PlainNMPC(model, scenario.Q, scenario.R, horizon=N)
            res = plain.solve(x, x_ref, u_ref, d_hat)
            print(res.status, f"J* = {res.J:.4f}, J0 = {res.J0:.4f}, backend = {plain.backend!r}")
            print("DPP:", plain.problem.is_dcp(dpp=True))
        """),
        md(r"""
        ## 1. The data are affine in the parameters

        cvxpy turns the problem into a cone program for Clarabel,

        $$\min_z \tfrac12 z^\top P z + q^\top z \quad \text{s.t.}\quad A z + s = b,\ s \in \mathcal K,$$

        where $z$ stacks $\tilde x$, $\tilde u$ and cvxpy's auxiliary variables. A problem is *DPP*
        (disciplined parametrized programming) when $P, q, A, b$ depend affinely on the parameters, so cvxpy
        can compute that map once. Check it: move the parameter `e_x` (the offset $x^r_i - x_{ref,i}$ of
        the cost) along a direction $\Delta$ and look at the second difference of $A$, $b$ and $q$.
        """),
        code("""
            def solver_data(problem):
                data, _, _ = problem.get_problem_data(cp.CLARABEL, enforce_dpp=True)
                return data["P"].toarray(), data["q"] if "q" in data else data["c"], data["A"].toarray(), data["b"]

            base = plain.e_x.value.copy()
            direction = np.random.default_rng(0).normal(size=base.shape)
            samples = []
            for t in (0.0, 1.0, 2.0):
                plain.e_x.value = base + t * direction
                samples.append(solver_data(plain.problem))
            plain.e_x.value = base
            for name, d0, d1, d2 in zip(("P", "q", "A", "b"), *samples, strict=True):
                second = np.max(np.abs(d2 - 2 * d1 + d0))
                print(f"{name}: shape {np.shape(d0)}, largest change {np.max(np.abs(d1 - d0)):.3g}, "
                      f"second difference {second:.1e}")
                assert second <= 1e-9 * (1 + np.max(np.abs(d0)))
        """),
        md(r"""
        Only $b$ moves with `e_x`: cvxpy gives the weighted residual $L_Q(\tilde x_i + e_{x,i})$ an auxiliary
        variable of its own, defined by an equality row, so the offset lands on the right-hand side; $A$ moves
        with $A_{k+i|k}, B_{k+i|k}$ and $L_P$. In every case the map is affine, so a solve needs only: gather the
        parameter values into one vector $p$, multiply by the fixed tensor, and hand the numbers to the solver.

        ## 2. Updating Clarabel in place

        `Problem.solve` redoes more than that at every call: it re-applies the parameters through scipy's
        sparse constructors, builds a new Clarabel solver and maps the solution back through cvxpy's
        reduction chain. `ClarabelProgram` (the package's default `backend="direct"`) keeps the tensors,
        keeps one Clarabel solver and calls its `update` with the new nonzeros (the sparsity pattern never
        changes); the solution is written back into the cvxpy variables and dual values. Same problem, same
        answer:
        """),
        code("""
            program = ClarabelProgram(plain.problem, plain.solver_options)

            def best_of(solve, repeats=30):
                times = []
                for _ in range(repeats):
                    start = time.perf_counter()
                    status = solve()
                    times.append(time.perf_counter() - start)
                return status, 1e3 * min(times)

            status_direct, t_direct = best_of(program.solve)
            du_direct, J_direct = plain.du.value.copy(), program.value

            def cvxpy_solve():
                plain.problem.solve(solver=cp.CLARABEL, **plain.solver_options)
                return plain.problem.status

            status_cvxpy, t_cvxpy = best_of(cvxpy_solve)
            print(f"ClarabelProgram.solve: {status_direct}, J* = {J_direct:.6f}, {t_direct:.2f} ms "
                  f"(of which inside Clarabel {1e3 * program.call_time:.2f} ms)")
            print(f"Problem.solve:         {status_cvxpy}, J* = {plain.problem.value:.6f}, {t_cvxpy:.2f} ms")
            print("largest |du_direct - du_cvxpy|:", np.max(np.abs(du_direct - plain.du.value)), "rad/s")
            assert status_direct == status_cvxpy == "optimal"
            assert np.allclose(du_direct, plain.du.value, atol=1e-6)
        """),
        md(r"""
        The times depend on the machine (and are not what the tests check); the ratio is what to look at. The
        benchmarks (`benchmarks/README.md`) measure it over whole runs.

        ## 3. How (15) reaches the solver

        The cost (12) is the squared norm of one stacked residual,
        $\mathcal J = \|r\|^2$ with $r = \big(L_Q(x_i - x_{ref,i}),\ L_R(u_i - u_{ref,i}),\ L_P(x_N - x_{ref,N})\big)$,
        so (15) is the cone $\|r\| \le \sqrt{\mathcal J_0}$: the same set. The package writes it that way (the
        Parameter is `sqrt_J0`); written literally, cvxpy turns each squared term of (12) into a cone of its
        own plus an epigraph variable. Compare the cone programs and Clarabel's iterations at $N = 10$.
        """),
        code("""
            N10 = 10
            x_ref10, u_ref10 = scenario.reference(scenario.Ts * (120 + np.arange(N10 + 1)))
            contractive = cm.ContractiveNMPC(model, scenario.Q, scenario.R, horizon=N10)
            res_c = contractive.solve(x, x_ref10, u_ref10[:N10], np.tile([0.3, 0.1, -0.2], (N10, 1)))
            print(contractive.constraints["(15)"][0])
            print(f"J = {contractive.J.value:.6f},  |r|^2 = {cp.norm(contractive.cost_residual).value ** 2:.6f}")

            J0 = cp.Parameter(nonneg=True, value=res_c.J0)
            others = [c for label, group in contractive.constraints.items() if label != "(15)" for c in group]
            forms = {
                "cone |r| <= sqrt(J0)": contractive.problem,
                "literal J <= J0": cp.Problem(cp.Minimize(contractive.J), others + [contractive.J <= J0]),
            }
            solutions = {}
            for label, problem in forms.items():
                data, _, _ = problem.get_problem_data(cp.CLARABEL, enforce_dpp=True)
                problem.solve(solver=cp.CLARABEL, **contractive.solver_options)
                solutions[label] = contractive.du.value.copy()
                print(f"{label:22s} cones {data['dims'].soc}, Clarabel iterations {problem.solver_stats.num_iters}, "
                      f"J* = {problem.value:.6f}")
            gap = np.max(np.abs(solutions["cone |r| <= sqrt(J0)"] - solutions["literal J <= J0"]))
            print("largest difference of du between the two forms:", gap)
            assert gap < 1e-5
        """),
        md(r"""
        Both forms give the same solution; the cone form gives Clarabel one cone for (15) instead of one per
        term of (12), and fewer iterations (here 8 against 12; 8 against 11 at $N = 50$ in the benchmarks). Its multiplier
        $\mu$ belongs to $\|r\| \le \sqrt{\mathcal J_0}$; `ctrl.dual("(15)")` reports the multiplier of the
        paper's form, $\lambda = \mu / (2\sqrt{\mathcal J_0})$ (the two Lagrangians have the same stationary
        point; `tests/test_clarabel_program.py` checks the same conversion for (21) against
        $d\mathcal J^*/d\mathcal J_0^\Delta$ by finite differences).

        ## Questions

        1. Which parameters of `PlainNMPC` change $A$ in the cone program, and which change only $q$ or $b$?
           Predict it from (9)-(12), then check with the second-difference test above.
        2. Show that $\lambda = \mu / (2\sqrt{\mathcal J_0})$: write the KKT stationarity condition of
           $\min \mathcal J$ s.t. $\mathcal J \le \mathcal J_0$ and of the cone form, and compare.
        3. Why can `ClarabelProgram` keep one solver and only update its numbers, while a problem whose
           *structure* changed (a new constraint, a longer horizon) needs a new one?
        """),
    ]


LESSONS: dict[str, Callable[[], list[Cell]]] = {
    "01_pendulum_linearization": lesson_01,
    "02_terminal_weight": lesson_02,
    "03_climb_forward_land": lesson_03,
    "04_spiral": lesson_04,
    "05_comparison": lesson_05,
    "06_contractive_constraint": lesson_06,
    "07_outer_tube": lesson_07,
    "08_inner_iterations": lesson_08,
    "09_inside_one_solve": lesson_09,
}


def render(name: str) -> str:
    """The JSON text of one lesson notebook."""
    return nbformat.writes(build_notebook(LESSONS[name]())) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare instead of writing; exit 1 on a difference")
    parser.add_argument("--only", nargs="+", metavar="NAME", help=f"only these lessons; known: {', '.join(LESSONS)}")
    args = parser.parse_args(argv)
    names = args.only or list(LESSONS)
    unknown = [n for n in names if n not in LESSONS]
    if unknown:
        parser.error(f"unknown lesson(s) {', '.join(unknown)}; known: {', '.join(LESSONS)}")
    LESSONS_DIR.mkdir(exist_ok=True)
    stale = []
    for name in names:
        path = LESSONS_DIR / f"{name}.ipynb"
        text = render(name)
        if args.check:
            if not path.exists() or path.read_text(encoding="utf-8") != text:
                stale.append(path.name)
        elif not path.exists() or path.read_text(encoding="utf-8") != text:
            path.write_text(text, encoding="utf-8")
            print(f"wrote {path.relative_to(REPO)}")
    if stale:
        print(f"out of date with tools/make_lessons.py: {', '.join(stale)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
