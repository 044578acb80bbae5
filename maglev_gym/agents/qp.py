"""Dense QPs with a constant Hessian: min 1/2 z'Hz + g'z s.t. l <= Cz <= u, lb <= z <= ub.

Only g, l and u change between solves (the MPC's Hessian, constraint matrix and box never do).
Two back ends solve the same problem:

* ``ProxsuiteQP``, the fast path: one ``proxsuite.proxqp.dense.QP`` kept alive and warm-started
  from the previous solution. It guards three proxsuite pitfalls (seen with 0.7.2 and 0.8.0):
  1. setting the warm-start option between ``init()`` and the first ``solve()`` segfaults, and
  2. so does ``update()`` before the first ``solve()``: the first call (and the first after a
     failure) does ``init`` with ``NO_INITIAL_GUESS``, solves, and only then switches to
     ``WARM_START_WITH_PREVIOUS_RESULT``; later calls ``update`` then ``solve``;
  3. the default stopping rule can report SOLVED after one iteration with stale multipliers:
     the duality-gap check is enabled;
  4. after a hard transient ``mu_in`` stays stuck near its minimum and iteration counts grow
     (here: max 419 instead of 43 on a 9 kN step): ``update`` resets ``mu_in`` to its default
     whenever the last solve left it below ``mu_in_floor`` (1e-3, where warm-started solves
     settle on the paper scenarios). Resetting on every update works too but forces a
     refactorization each step (+7 us median here), so it is done only when needed;
  5. it can report PRIMAL_INFEASIBLE on the (always feasible) soft-constrained MPC QP: its
     infeasibility test is switched off (``eps_primal_inf`` 1e-14); a failure of any kind
     makes the caller fall back and the next call start cold.
* ``QpsolversQP``: any solver of ``qpsolvers`` by name, set up afresh on every solve (exact
  active-set answers with ``daqp`` or ``quadprog``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import proxsuite
import qpsolvers

_SOLVED = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED

FAST_PATH = "proxsuite"
"""The solver name that selects the persistent, warm-started proxsuite fast path."""


def solver_names() -> list[str]:
    """Solver names an MPC config may give: the fast path and qpsolvers' available solvers."""
    return [FAST_PATH, *sorted(qpsolvers.available_solvers)]


class QPSolution(NamedTuple):
    """A solve's primal solution, success flag and iteration count (0 where not reported)."""

    x: np.ndarray
    ok: bool
    iterations: int


@dataclass(frozen=True)
class BoxQP:
    """One QP instance in the two-sided form shared by both back ends (infinite sides allowed)."""

    H: np.ndarray
    g: np.ndarray
    C: np.ndarray
    l: np.ndarray  # noqa: E741 - the QP literature's name
    u: np.ndarray
    lb: np.ndarray
    ub: np.ndarray

    def one_sided(self) -> tuple[np.ndarray, np.ndarray]:
        """(G, h) with G z <= h holding the finite sides of l <= C z <= u."""
        up, low = np.isfinite(self.u), np.isfinite(self.l)
        return (np.vstack([self.C[up], -self.C[low]]),
                np.concatenate([self.u[up], -self.l[low]]))

    def to_qpsolvers(self) -> qpsolvers.Problem:
        """The problem as a ``qpsolvers.Problem`` (one-sided inequalities)."""
        G, h = self.one_sided()
        return qpsolvers.Problem(self.H, self.g, G, h, lb=self.lb, ub=self.ub)


def unconstrained_minimizer(H: np.ndarray, g: np.ndarray) -> np.ndarray:
    """The closed form z* = -H^{-1} g of an unconstrained strictly convex QP."""
    return -np.linalg.solve(H, g)


def newton_step(H: np.ndarray, g: np.ndarray, z: np.ndarray) -> np.ndarray:
    """One Newton iteration of Eq. 19, z - H^{-1} grad J(z), on J = 1/2 z'Hz + g'z.

    J is quadratic, so from any z this lands on the unconstrained minimizer.
    """
    return z - np.linalg.solve(H, H @ z + g)


class ProxsuiteQP:
    """The fast path: one warm-started proxsuite dense QP (H, C and the box fixed)."""

    def __init__(self, H: np.ndarray, C: np.ndarray, lb: np.ndarray, ub: np.ndarray,
                 eps_abs: float = 1e-9, max_iter: int = 1000, mu_in_floor: float = 1e-3) -> None:
        self.H, self.C, self.lb, self.ub = H, C, lb, ub
        self.mu_in_floor = mu_in_floor
        self.mu_in_resets = 0
        n, m = H.shape[0], C.shape[0]
        self.qp = proxsuite.proxqp.dense.QP(n, 0, m, True)
        st = self.qp.settings
        st.eps_abs = eps_abs
        st.eps_rel = 0.0
        st.check_duality_gap = True            # pitfall 3: no SOLVED on stale multipliers
        st.eps_duality_gap_abs = eps_abs
        st.eps_duality_gap_rel = 0.0
        st.eps_primal_inf = 1e-14               # pitfall 5: no false PRIMAL_INFEASIBLE
        st.max_iter = max_iter
        st.verbose = False
        st.initial_guess = proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS
        self.default_mu_in = float(st.default_mu_in)
        self.solved_once = False

    def solve(self, g: np.ndarray, l: np.ndarray, u: np.ndarray) -> QPSolution:  # noqa: E741
        """Solve with the linear term ``g`` and the bounds ``l <= C z <= u``, warm-started."""
        qp = self.qp
        if not self.solved_once:
            # Pitfalls 1-2: init, solve cold, and only then ask for warm starts.
            qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS
            qp.init(self.H, g, None, None, self.C, l, u, self.lb, self.ub)
            qp.solve()
            self.solved_once = True
            qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        else:
            if qp.results.info.mu_in < self.mu_in_floor:  # pitfall 4: unstick mu_in
                self.mu_in_resets += 1
                qp.update(g=g, l=l, u=u, mu_in=self.default_mu_in)
            else:
                qp.update(g=g, l=l, u=u)
            qp.solve()
        res = qp.results
        x = res.x
        ok = res.info.status == _SOLVED and math.isfinite(x[0]) and math.isfinite(x[-1])
        if not ok:
            self.solved_once = False  # start cold next time
        return QPSolution(x, ok, res.info.iter)


class QpsolversQP:
    """Any qpsolvers solver, with the problem set up afresh on every solve."""

    def __init__(self, H: np.ndarray, C: np.ndarray, lb: np.ndarray, ub: np.ndarray,
                 solver: str, eps_abs: float = 1e-9) -> None:
        if solver not in qpsolvers.available_solvers:
            raise ValueError(f"solver {solver!r} is not available in qpsolvers; allowed: "
                             f"{solver_names()}")
        self.H, self.C, self.lb, self.ub = H, C, lb, ub
        self.solver = solver
        self.options: dict[str, Any] = (
            {"eps_abs": eps_abs, "eps_rel": 0.0} if solver == "proxqp" else {})

    def solve(self, g: np.ndarray, l: np.ndarray, u: np.ndarray) -> QPSolution:  # noqa: E741
        """Solve with the linear term ``g`` and the bounds ``l <= C z <= u``, from scratch."""
        problem = BoxQP(self.H, g, self.C, l, u, self.lb, self.ub).to_qpsolvers()
        try:
            sol = qpsolvers.solve_problem(problem, solver=self.solver, **self.options)
        except Exception:  # a solver error must never stop the control loop
            return QPSolution(np.full(self.H.shape[0], np.nan), False, 0)
        x = sol.x
        ok = bool(sol.found) and x is not None and bool(np.all(np.isfinite(x)))
        return QPSolution(x if x is not None else np.full(self.H.shape[0], np.nan), ok, 0)


def make_solver(name: str, H: np.ndarray, C: np.ndarray, lb: np.ndarray, ub: np.ndarray,
                eps_abs: float, max_iter: int) -> ProxsuiteQP | QpsolversQP:
    """The fast path for ``"proxsuite"``, else the named qpsolvers solver."""
    if name == FAST_PATH:
        return ProxsuiteQP(H, C, lb, ub, eps_abs, max_iter)
    return QpsolversQP(H, C, lb, ub, name, eps_abs)
