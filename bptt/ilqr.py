"""A second-order backward sweep on the paper's Jacobians: iLQR and DDP (beyond the paper).

The backward-in-time recursion of Sec. III carries the *first* derivative of
the cost back along the trajectory. Carrying a quadratic model of the cost-to-go
instead, on the same basic Jacobians ``X(i), U(i)`` of eq. (36), gives a
backward **Riccati** sweep and Newton-type steps: the iterative linear-quadratic
regulator (iLQR; Li & Todorov 2004, Tassa, Erez & Todorov 2012), and with the
second derivatives of the dynamics, differential dynamic programming (DDP;
Mayne 1966, Jacobson & Mayne 1970).

Scope: Adams order ``k = 1``, the explicit Euler map
``x(i+1) = x(i) + tau phi(x(i), u(i), t_i)`` with the cost state of eq. (11),
so ``J = sum_i tau F(x(i), u(i), t_i) + Phi(x(N))`` (eqs. (8), (9), (12)).
For ``k > 1`` the Riccati sweep would run over the extended state of eq. (17)
(``nk`` states) and through the RK4 start-up steps; that is not done here.

One iteration
-------------
1. Linearise along the current trajectory: ``A(i) = I + tau X(i)``,
   ``B(i) = tau U(i)`` (eq. (36), from :meth:`Discretization.jacobians`:
   bitwise the adjoint's columns, computed in parallel as there), the
   gradient of ``tau F``, and a quadratic model of the stage cost: the
   Hessian of the plain running cost ``F0`` from ``Problem(running_cost_hessian=...)``,
   else by forward differences of ``running_cost_gradient``, else by second
   differences of ``F0``; the
   penalties of eq. (8) by their Gauss–Newton terms
   ``K_h h^2 -> 2 K_h h_z h_z^T`` and ``K_g g^2 H+(g) -> 2 K_g g_z g_z^T`` on the
   active ``g >= 0``; the terminal cost ``Phi0`` by differences and
   ``K_b b^2 -> 2 K_b b_x b_x^T``. The same Jacobians give the adjoint
   gradient (bitwise that of :meth:`Discretization.value_and_gradient`).
2. Backward Riccati sweep (``_ilqr_kernels.riccati``) with the
   Levenberg–Marquardt term ``mu tau I`` on ``Q_uu`` (``mu`` times the
   ``L2(0, tf)`` metric of the controls): feed-forward ``k(i)`` and feedback
   ``K(i)``. ``ilqr`` drops the second derivatives of the dynamics
   (Gauss–Newton on the discrete map); ``ddp`` adds
   ``tau sum_r V_x,r(i+1) phi_r,zz``: by forward differences of the exact
   Jacobian when the problem gives one (``n + m + 1`` Jacobian calls per step),
   else by second differences of ``phi`` (``O((n+m)^2)`` dynamics calls per
   step); worth it when the curvature sits in the dynamics (a cost linear in the
   final state; the saturating tyres of the car).
   An inequality that is inactive but that the step ``k(i)`` would violate
   enters that step's model with its Gauss–Newton term
   ``tau K_g (g + g_z dz)^2`` (a predicted active set, as in semismooth
   Newton); otherwise the model ignores the penalty beyond the kink of
   ``H+`` and the step overshoots deep into it.
3. Forward line search on the true nonlinear rollout: closed loop
   ``u(i) = ubar(i) + alpha k(i) + K(i) (x(i) - xbar(i))``, ``alpha = 1, 1/2, ...``,
   the states, slopes and cost of that rollout computed in the same pass, bitwise
   those of :meth:`Discretization.trajectory` (so the accepted rollout is the next
   linearisation's trajectory, no pass computed twice); Armijo's test against
   the slope ``dJ/dalpha`` at 0 of that rollout (the adjoint gradient times
   the linearised closed-loop control change; a step whose slope is not
   negative is rejected without trials).
4. ``mu`` adapts as in Tassa et al.: shrunk after a step with ``alpha >= 1/2``
   (to 0 below ``mu_min``), grown when ``Q~_uu`` is not positive definite,
   when no ``alpha`` is accepted or only one below 1/8 (the model held for a
   short step only), then to at least the value at which the gradient
   part of the step moves no control by more than ``max(1, |u|_max)`` (with
   no curvature in some direction the step there is set by ``mu`` alone).

With ``mu = 0`` on a linear–quadratic problem the first step is the exact
discrete optimum (the Riccati solution).

Control bounds
--------------
With ``Problem(u_bounds=(lo, hi))`` both methods are control-limited DDP
(Tassa, Mansard & Todorov 2014): the step of each grid point solves the box QP
``min 0.5 k^T Q~_uu k + Q_u^T k``, ``lo - u <= k <= hi - u`` (projected Newton,
:mod:`bptt._boxqp`, warm-started from the previous sweep's ``k``), the feedback
``K`` acts on the free controls only (clamped rows zero), and the forward pass
clamps ``u + alpha k + K dx`` into the box. Every iterate is feasible (``u0`` is
first clipped into the box). The bounds replace, not add to, penalties:
declare an actuator limit either as ``u_bounds`` or as an inequality of eq. (4).
``grad_norm`` is then that of the *projected* gradient (entries pushing a
control on its bound outward set to zero), zero exactly at a KKT point; the
stopping tests use it. Without bounds every result is bitwise as before.

Multiple shooting
-----------------
:func:`fddp` starts from shooting nodes ``x(0..N)`` with gaps between them
(feasibility-driven DDP, Mastalli et al. 2020): the same sweep with the value
gradient taken at the end of each gap, a forward pass that shrinks every gap by
``1 - alpha``, and iLQR's iterations once a full step has closed them.

Iterations are Newton-like where the model is good: iLQR needs 3 on the
18-state oscillator chain, DDP 4 on parallel reactions (to 1e-6). Where the
cost has no curvature in ``u`` along a singular arc (catalyst mixing), both
fall back to regularised gradient steps there and need ~100 iterations.
"""

from __future__ import annotations

import numpy as np

from . import _bounds, _checks
from . import _ilqr_kernels as IK
from . import _kernels as K
from .discrete import Discretization, NonFiniteError, Trajectory
from .result import OptimizeResult, Record, make_result, progress_bar
from .status import Status, zero_gradient_message, zero_gradient_refuted
from .steps import DIVERGENCE_FACTOR

__all__ = ["ilqr", "ddp", "newton", "fddp", "Model", "CURVATURES"]


def ilqr(disc: Discretization, u0, max_iter: int = 100, tol: float = 1e-10, callback=None,
         progress: bool = False, **options) -> OptimizeResult:
    """Minimise ``disc.cost`` by iLQR: Gauss–Newton Riccati sweeps (dynamics second
    derivatives dropped), Levenberg–Marquardt regularisation, line search.

    Parameters
    ----------
    disc : Discretization
        Must have ``order = 1`` (explicit Euler); raises ``ValueError`` otherwise.
    u0 : array (N, n_u)
        Initial control (clipped into ``disc.u_lower <= u <= disc.u_upper`` when
        the problem has ``u_bounds``).
    max_iter : int
        Number of iterations (backward sweep + line search; a rejected line
        search counts as one).
    tol : float
        Converged when the decrease the quadratic model predicts for the full
        step is at most ``tol |J|`` and either ``mu <= mu_min`` or
        ``|g| <= sqrt(tol) |g0|``; or when no step decreases the cost, the
        slope of the full step is below ``tol |J|`` and ``|g| <= sqrt(tol) |g0|``
        (nothing left to resolve at working precision).
    callback : callable(iteration, u, cost, grad_norm) -> bool, optional
        Called after every accepted step; return True to stop.
    progress : bool
        Show a progress bar.
    **options
        ``gtol`` (0: stop when ``|g| <= gtol |g0|``), ``mu0`` (0, initial
        regularisation), ``mu_min`` (1e-6), ``mu_max`` (1e12), ``mu_factor``
        (2, Tassa's ``Delta_0``), ``armijo`` (1e-4), ``max_halvings`` (12).

    Returns
    -------
    OptimizeResult
        ``method="ilqr"``; ``history`` has cost, grad_norm (the adjoint's
        gradient at each iterate, bitwise that of
        :meth:`Discretization.value_and_gradient`), eta (the accepted line
        search step ``alpha``, NaN when rejected), beta (NaN), time, accepted
        and reg (the ``mu`` of that iteration's sweep). ``n_eval`` counts
        rollouts (cost evaluations); each accepted step adds one linearisation.
    """
    return _solve(disc, u0, "ilqr", max_iter, tol, callback, progress, options)


def ddp(disc: Discretization, u0, max_iter: int = 100, tol: float = 1e-10, callback=None,
        progress: bool = False, **options) -> OptimizeResult:
    """As :func:`ilqr`, with the second derivatives of the dynamics in the sweep (DDP).

    ``Q`` gains ``tau sum_r V_x,r(i+1) d2 phi_r / dz2``, by forward second
    differences of ``V_x(i+1) . phi`` inside the backward sweep. The penalty
    terms keep their Gauss–Newton form. ``method="ddp"`` in the result.
    """
    return _solve(disc, u0, "ddp", max_iter, tol, callback, progress, options)


def newton(disc: Discretization, u0, max_iter: int = 100, tol: float = 1e-10, callback=None,
           progress: bool = False, **options) -> OptimizeResult:
    """As :func:`ilqr`, with the exact Newton step of the discrete problem: the stagewise
    Newton method (Pantoja 1988; Dunn & Bertsekas 1989).

    ``Q`` gains ``tau sum_r lam_r(i+1) d2 phi_r / dz2`` with the costates ``lam`` of the
    adjoint sweep (eq. (30)) in place of DDP's ``V_x(i+1)``: the Hessian of the
    discrete Lagrangian, so with ``mu = 0`` the step is Newton's on ``J(u)``
    (quadratic convergence near a minimum where that Hessian is positive definite).
    As the costates are known before the sweep, the second derivatives are computed
    for all steps at once, in parallel as the Jacobians, from differences of the exact
    dynamics Jacobian when the problem has one (``1 + n + m`` Jacobian calls per step;
    else second differences of ``lam . phi``). ``method="newton"`` in the result.
    """
    return _solve(disc, u0, "newton", max_iter, tol, callback, progress, options)


#: the curvature models of the sweep: dynamics second derivatives dropped (iLQR), weighted
#: by DDP's value gradient ``V_x(i+1)``, or by the adjoint's costates (stagewise Newton)
CURVATURES = ("gauss-newton", "ddp", "newton")


_DEFAULTS = {"gtol": 0.0, "mu0": 0.0, "mu_min": 1e-6, "mu_max": 1e12, "mu_factor": 2.0,
             "armijo": 1e-4, "max_halvings": 12}


def _options(disc, max_iter, tol, options, defaults=None, label="'ilqr'/'ddp'"):
    if not isinstance(disc, Discretization):
        raise TypeError(f"disc must be a bptt.Discretization, got {type(disc).__name__}")
    if disc.order != 1:
        raise ValueError(
            f"iLQR/DDP here needs the explicit Euler map, discretize(..., order=1); got "
            f"order = {disc.order} (the Riccati sweep over the extended Adams state of "
            f"eq. (17) and the RK4 start-up is not implemented)")
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 0:
        raise ValueError(f"max_iter must be a non-negative integer, got {max_iter!r}")
    if not (np.isfinite(tol) and tol >= 0):
        raise ValueError(f"tol must be a finite float >= 0, got {tol!r}")
    defaults = _DEFAULTS if defaults is None else defaults
    unknown = sorted(set(options) - set(defaults))
    if unknown:
        raise TypeError(f"option {unknown[0]!r} is not used by method {label} (its "
                        f"options: max_iter, tol, callback, progress, {', '.join(defaults)})")
    o = dict(defaults, **options)
    for name in ("gtol", "mu0", "mu_min", "mu_max", "armijo"):
        if name not in o:
            continue
        v = o[name]
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) \
                or not (np.isfinite(v) and v >= 0):
            raise ValueError(f"{name} must be a finite float >= 0, got {v!r}")
    if not o["mu_min"] > 0 or not o["mu_max"] > o["mu_min"]:
        raise ValueError(f"need 0 < mu_min < mu_max, got mu_min={o['mu_min']!r}, "
                         f"mu_max={o['mu_max']!r}")
    if not (np.isfinite(o["mu_factor"]) and o["mu_factor"] > 1):
        raise ValueError(f"mu_factor must be a finite float > 1, got {o['mu_factor']!r}")
    if not o.get("armijo", 0.0) < 1:
        raise ValueError(f"armijo must be in [0, 1), got {o['armijo']!r}")
    mh = o["max_halvings"]
    if isinstance(mh, bool) or not isinstance(mh, (int, np.integer)) or mh < 0:
        raise ValueError(f"max_halvings must be a non-negative integer, got {mh!r}")
    return o


class Model:
    """Linearisation of the discrete map along one trajectory, and the Riccati sweep on it
    (public for profiling: ``linearize(trajectory)``, ``sweep(mu)``, ``rollout(alpha, U, X)``)."""

    def __init__(self, disc, curvature="gauss-newton"):
        pr = disc.problem
        N, n, m = disc.N, disc.n_x, disc.n_u
        if curvature is False or curvature is True:      # the older second_order flag
            curvature = CURVATURES[int(curvature)]
        if curvature not in CURVATURES:
            raise ValueError(f"curvature must be one of {CURVATURES}, got {curvature!r}")
        self.disc, self.curvature = disc, curvature
        self.second_order = int(curvature == "ddp")
        self.has_jac = int(pr.dynamics_jacobian is not None)
        # the costates lam(i+1) of every step, for the stagewise Newton terms
        self.LAM = np.empty((N if curvature == "newton" else 0, n))
        self.fns = pr.functions()            # phi, F0, g, h, Phi0, b, jac (named)
        self.w = (pr.inequality_weight, pr.equality_weight, pr.final_weight)
        self.p, self.tau = pr.params, disc.tau
        self.x0, self.pw, self.wb = pr.x0.copy(), pr.params.copy(), pr.final_weight.copy()
        self.has_F0 = int(pr.running_cost is not None)
        self.has_Phi0 = int(pr.terminal_cost is not None)
        dv = pr.derivatives()
        self.dF0, self.dg, self.dh = dv.running_cost_gradient, dv.inequality_jacobian, \
            dv.equality_jacobian
        self.cmode = ((IK.CMODE_G if pr.inequality_jacobian is not None else 0)
                      | (IK.CMODE_H if pr.equality_jacobian is not None else 0))
        # per-step status of the parallel kernels (stage model, Newton terms)
        self.status = np.zeros(N, dtype=np.int64)
        self.d2F0 = pr.hessian()
        self.hmode = (IK.HESS_EXACT if pr.running_cost_hessian is not None else
                      IK.HESS_GRAD_DIFF if pr.running_cost_gradient is not None else
                      IK.HESS_DIFF2)
        self.HZ = np.empty((N, n + m, n + m))
        self.G0, self.GZ = np.zeros((N, pr.n_g)), np.zeros((N, pr.n_g, n + m))
        self.Vxx = np.empty((n, n))
        # KFF starts at zero: with bounds it is the box QP's warm start
        self.KFF, self.KFB = np.zeros((N, m)), np.empty((N, m, n))
        self.lo, self.hi = disc.u_lower, disc.u_upper
        self.bounded = self.lo is not None
        # writable copies for the kernels (0 rows: unbounded)
        self.LO = np.array(self.lo) if self.bounded else np.empty((0, m))
        self.HI = np.array(self.hi) if self.bounded else np.empty((0, m))
        self.dV = np.empty(4)
        # gaps between shooting nodes (FDDP) and the V_xx of every node; 0 rows: a rollout
        self.NOGAP, self.GAP = np.empty((0, n)), np.empty((0, n))
        self.VXX = np.empty((0, n, n))
        self.G = np.empty((N, m))

    def linearize(self, tr):
        """Jacobians, Hessians and the adjoint gradient at ``tr``; False if non-finite."""
        phi, F0, g, h, Phi0, b, _ = self.fns
        wg, wh, wb = self.w
        try:
            XJ, UJ = self.disc.jacobians(tr)         # eq. (36), bitwise the adjoint's
        except NonFiniteError:
            return False
        args = (F0, g, h, self.dF0, self.d2F0, self.dg, self.dh, self.hmode, self.cmode, wg,
                wh, self.p, self.has_F0, self.tau, tr.x, tr.u, XJ, UJ, self.HZ, self.G0,
                self.GZ)
        with self.disc._parallel() as workers:
            IK.stage_hessians_parallel(*args, self.status, workers)
        if np.any(self.status == 1):
            IK.stage_hessians(*args)        # serially: the callable's own exception
            raise RuntimeError("a callable raised in the parallel stage model but not when "
                               "replayed serially")
        if np.any(self.status):
            return False
        xN = tr.x[-1].copy()
        Vx = self.disc.terminal_gradient(xN)
        if IK.terminal_hessian(Phi0, b, wb, self.p, self.has_Phi0, xN, self.Vxx) >= 0:
            return False
        if IK.adjoint_gradient(Vx, self.tau, XJ, UJ, self.G, self.LAM) >= 0:
            return False
        if self.curvature == "newton" and not self._newton_terms(tr):
            return False
        self.tr, self.XJ, self.UJ, self.Vx = tr, XJ, UJ, Vx
        return True

    def _newton_terms(self, tr):
        """``HZ[i] += tau (lam(i+1) . phi)_zz`` at every step (stagewise Newton); False if
        not finite. A callable that raises is replayed for the message."""
        d = self.disc
        with d._parallel() as workers:
            IK.newton_hessians(self.fns.dynamics, self.fns.dynamics_jacobian, self.has_jac,
                               self.p, self.tau, tr.x, tr.u, self.LAM, self.HZ, self.status,
                               workers)
        raised = np.flatnonzero(self.status == 1)
        if raised.size:
            i = int(raised[0])
            raise _checks.point_failure(d, "newton hessians", tr.x[i], tr.u[i], float(d.t[i]),
                                        RuntimeError("newton hessians"))
        return not np.any(self.status)

    def sweep(self, mu):
        """Riccati sweep with regularisation ``mu``; True if every ``Q~_uu`` was pos. definite."""
        tr = self.tr
        st = IK.riccati(self.fns.dynamics, self.fns.dynamics_jacobian, self.has_jac,
                        self.second_order, self.p, self.tau, float(mu), tr.x,
                        tr.u, self.XJ, self.UJ, self.HZ, self.w[0], self.G0, self.GZ, self.Vx,
                        self.Vxx, self.KFF, self.KFB, self.dV, self.LO, self.HI, self.GAP,
                        self.VXX)
        return st < 0

    def set_gaps(self, GAP):
        """Gaps ``(N+1, n)`` between the shooting nodes of the current trajectory, or None
        (a rollout): used by :meth:`sweep` and :meth:`trial` (FDDP)."""
        if GAP is None:
            self.GAP, self.VXX = self.NOGAP, np.empty((0,) + self.Vxx.shape)
        else:
            self.GAP = GAP
            if self.VXX.shape[0] != GAP.shape[0]:
                self.VXX = np.empty((GAP.shape[0],) + self.Vxx.shape)

    def nodes(self, X, U):
        """The :class:`Trajectory` of shooting nodes ``X`` (N+1, n) with controls ``U``: slopes
        and running cost at the nodes, ``cost`` the multiple-shooting cost
        ``sum tau F(x(i), u(i)) + Phi(x(N))``; and the gaps (N+1, n). None if non-finite."""
        d = self.disc
        phi, F0, g, h = self.fns[:4]
        N, n = d.N, d.n_x
        C, Fs, Fc = np.empty(N + 1), np.zeros((N + 1, n)), np.zeros(N + 1)
        GAP = np.empty((N + 1, n))
        st = IK.shooting_nodes(phi, F0, g, h, self.p, self.w[0], self.w[1], self.tau,
                               d.coefficients, d.cost_weights, X, U, C, Fs, Fc, GAP)
        if st <= -2:
            i = -2 - st
            raise _checks.point_failure(d, "fddp nodes", X[i], U[i], float(d.t[i]),
                                        RuntimeError("shooting nodes"), differentiate=False)
        if st >= 0:
            return None
        J = C[N] + K.terminal(self.fns.terminal_cost, self.fns.final, self.pw, self.wb, 0,
                              X[N].copy())
        if not np.isfinite(J):
            return None
        return Trajectory(u=U, x=X, c=C, f=Fs, fc=Fc, cost=float(J)), GAP

    def slope(self):
        """dJ/dalpha of the closed-loop step at alpha = 0 (Armijo's reference)."""
        return IK.slope(self.tau, self.XJ, self.UJ, self.KFF, self.KFB, self.G, self.tr.u,
                        self.LO, self.HI)

    def projected_gradient(self):
        """The adjoint gradient, projected on the box (itself without bounds)."""
        return _bounds.projected_gradient(self.G, self.tr.u, self.lo, self.hi)

    def rollout(self, alpha, U, X):
        """Closed-loop states and controls of step ``alpha`` into ``X, U``; False if
        non-finite (no cost: :meth:`trial` is the line search's pass)."""
        tr = self.tr
        return IK.rollout(self.fns.dynamics, self.p, tr.x[0].copy(), self.tau, float(alpha), tr.u,
                          tr.x, self.KFF, self.KFB, U, X, self.LO, self.HI) < 0

    def trial(self, alpha):
        """The closed-loop rollout of step ``alpha`` as a :class:`Trajectory` of its controls
        (bitwise ``disc.trajectory(u)``, computed in the same pass); None if non-finite.
        A callable that raises is replayed by :meth:`Discretization.trajectory`, whose
        error names it, the step and the time."""
        d, tr = self.disc, self.tr
        phi, F0, g, h = self.fns[:4]
        N, n, m = d.N, d.n_x, d.n_u
        U, X = np.empty((N, m)), np.empty((N + 1, n))
        C, Fs, Fc = np.empty(N + 1), np.zeros((N + 1, n)), np.zeros(N + 1)
        st = IK.rollout_trajectory(phi, F0, g, h, self.p, self.w[0], self.w[1], self.x0,
                                   self.tau, d.coefficients, d.cost_weights, float(alpha), tr.u,
                                   tr.x, self.KFF, self.KFB, self.LO, self.HI, self.GAP, U, X,
                                   C, Fs, Fc)
        if st <= -2:
            i = -2 - st
            if self.GAP.shape[0]:   # nodes with gaps: replay the one point
                raise _checks.point_failure(d, "fddp line search", X[i], U[i], float(d.t[i]),
                                            RuntimeError("rollout"), differentiate=False)
            U[i + 1:] = tr.u[i + 1:]
            d.trajectory(U)         # raises the replayed error of step i
            raise RuntimeError(f"the line search's rollout failed at step {i}, but a replay "
                               "of that step did not")
        if st >= 0:
            return None
        try:
            J = C[N] + K.terminal(self.fns.terminal_cost, self.fns.final, self.pw, self.wb, 0,
                                  X[N])
        except Exception:       # noqa: BLE001 - replayed for the message
            d.trajectory(U)
            raise
        if not np.isfinite(J):
            return None
        return Trajectory(u=U, x=X, c=C, f=Fs, fc=Fc, cost=float(J))


class _Mu:
    """Levenberg–Marquardt parameter with Tassa et al.'s (2012) growing factor."""

    def __init__(self, mu0, mu_min, mu_max, factor):
        self.mu, self.min, self.max, self.f0, self.delta = float(mu0), mu_min, mu_max, factor, 1.0

    def increase(self, floor=0.0):
        self.delta = max(self.f0, self.delta * self.f0)
        self.mu = max(self.min, floor, self.mu * self.delta)
        return self.mu <= self.max

    def decrease(self):
        self.delta = min(1.0 / self.f0, self.delta / self.f0)
        self.mu = self.mu * self.delta if self.mu * self.delta > self.min else 0.0


def _solve(disc, u0, method, max_iter, tol, callback, progress, options):
    o = _options(disc, max_iter, tol, options)
    u = _bounds.project(disc.check_u(u0), disc.u_lower, disc.u_upper).copy()
    try:
        tr = disc.trajectory(u)
    except NonFiniteError as exc:
        raise NonFiniteError(f"u0 gives a non-finite cost: {exc}") from exc
    model = Model(disc, {"ilqr": "gauss-newton"}.get(method, method))
    if not model.linearize(tr):
        raise NonFiniteError("u0 gives non-finite Jacobians or Hessians")
    J, n_eval = tr.cost, 1
    gn = g0 = float(np.linalg.norm(model.projected_gradient()))
    mu = _Mu(o["mu0"], o["mu_min"], o["mu_max"], o["mu_factor"])
    rec = Record(tr.u.ravel(), J, g0, extra=("reg",), reg=mu.mu)
    floor = -DIVERGENCE_FACTOR * max(abs(J), 1.0)
    alphas = 0.5 ** np.arange(o["max_halvings"] + 1)
    bar = progress_bar(progress, max_iter, method)
    status, message, it = Status.MAX_ITER, f"reached max_iter = {max_iter}", 0

    def mu_floor():
        # when mu has to grow, start where the gradient part of the step, G / (mu tau), moves
        # no control by more than max(1, |u|_max): with no curvature in some direction the
        # step there is set by mu alone
        return (np.max(np.abs(model.projected_gradient()))
                / (disc.tau * max(1.0, np.max(np.abs(model.tr.u)))))

    def regularised_sweep():
        while not model.sweep(mu.mu):
            if not mu.increase(mu_floor()):
                return False
        return True

    def stop_test(it):
        """Before a step: ``(status, message)`` if the model predicts (almost) nothing more."""
        if gn == 0.0:
            # the sweep's gradient comes from the same Jacobians: check it against the
            # Discretization's adjoint and the cost itself before claiming a stationary point
            G_adj = disc.gradient(model.tr.u)
            if model.bounded and np.any(G_adj != 0.0):
                P = _bounds.projected_gradient(G_adj, model.tr.u, model.lo, model.hi)
                if np.any(P != 0.0):
                    return Status.NO_PROGRESS, zero_gradient_message(
                        float(np.max(np.abs(P))), it)
                return Status.CONVERGED, (
                    f"converged: the projected gradient is exactly zero after {it} iterations "
                    f"(every nonzero entry of the adjoint's gradient pushes a control on its "
                    f"bound outward: a KKT point)")
            slope = (float(np.max(np.abs(G_adj))) if np.any(G_adj != 0.0) else
                     zero_gradient_refuted(lambda w: disc.cost(w.reshape(u.shape)),
                                           model.tr.u.ravel(), J))
            if slope is not None:
                return Status.NO_PROGRESS, zero_gradient_message(slope, it)
            return Status.CONVERGED, (f"converged: the gradient is exactly zero after {it} "
                                      f"iterations (confirmed by central differences of the cost)")
        if o["gtol"] > 0 and gn <= o["gtol"] * g0:
            return Status.CONVERGED, f"converged: |g| <= {o['gtol']:g} |g0| after {it} iterations"
        pred = -(model.dV[0] + model.dV[1])
        # a large mu also makes the predicted decrease small: then demand a small gradient
        if pred <= tol * abs(J) and (mu.mu <= o["mu_min"] or gn <= np.sqrt(tol) * g0):
            return Status.CONVERGED, (f"converged: predicted decrease {pred:.3g} <= {tol:g} |J| "
                                      f"after {it} iterations")
        return None

    swept = regularised_sweep()
    for it in range(1, max_iter + 1):
        if not swept:
            status, message = Status.NO_PROGRESS, (
                f"stopped after {it - 1} iterations: Q_uu not positive definite up to "
                f"mu = {o['mu_max']:g}")
            it -= 1
            break
        stop = stop_test(it - 1)
        if stop:
            (status, message), it = stop, it - 1
            break
        mu_used = mu.mu
        accepted = None
        slope = model.slope()
        for alpha in alphas if slope < 0.0 else ():
            tr_new = model.trial(alpha)
            if tr_new is None:
                continue
            n_eval += 1
            if tr_new.cost < J and tr_new.cost - J <= o["armijo"] * alpha * slope:
                accepted = alpha
                break
        bar.update(1)
        if accepted is not None and not model.linearize(tr_new):
            # finite cost but non-finite derivatives there: reject the step
            accepted = None
            if not model.linearize(tr):
                status, message = Status.NON_FINITE, (
                    f"stopped at iteration {it}: the derivatives became non-finite")
                rec.add(J, np.nan, np.nan, np.nan, False, reg=mu_used)
                break
        if accepted is None:
            rec.add(J, gn, np.nan, np.nan, False, reg=mu_used)
            if -slope <= tol * abs(J) and gn <= np.sqrt(tol) * g0:
                status, message = Status.CONVERGED, (
                    f"converged: no decrease resolvable at working precision after {it} "
                    f"iterations (slope {slope:.3g}, |g| = {gn:.3g})")
                break
            if not mu.increase(mu_floor()):
                status, message = Status.NO_PROGRESS, (
                    f"stopped at iteration {it}: no step decreased the cost up to "
                    f"mu = {o['mu_max']:g} (|g| = {gn:.3g})")
                break
            swept = regularised_sweep()
            continue
        tr, J = tr_new, tr_new.cost
        gn = float(np.linalg.norm(model.projected_gradient()))
        rec.take(tr.u.ravel(), J)
        rec.add(J, gn, accepted, np.nan, True, reg=mu_used)
        bar.set_postfix(J=f"{J:.10g}", refresh=False)
        if J < floor:
            status, message = Status.DIVERGED, (
                f"diverged at iteration {it}: J = {J:.3g} < -{DIVERGENCE_FACTOR:g} max(|J0|, 1): "
                f"the cost is unbounded below")
            break
        if accepted >= 0.5:
            mu.decrease()
        elif accepted < 0.125:          # the model held only for a short step: trust it less
            mu.increase(mu_floor())
        if callback is not None and callback(it, tr.u.copy(), J, gn):
            status, message = Status.CALLBACK, f"stopped by callback at iteration {it}"
            break
        swept = regularised_sweep()
    else:
        if swept:
            stop = stop_test(max_iter)
            if stop:
                status, message = stop
    bar.close()
    return make_result(disc, rec, status, message, it, n_eval, method)


# ---------------------------------------------------------------- feasibility-driven DDP
#: FDDP's options: iLQR's, and while gaps remain Crocoddyl's acceptance ratios (Mastalli et
#: al. 2020) in place of Armijo's test: a step that lowers the model's cost must give
#: ``accept`` of the predicted decrease, one that raises it (closing gaps) at most
#: ``accept_increase`` times the predicted increase
FDDP_DEFAULTS = dict(_DEFAULTS)
FDDP_DEFAULTS.update(accept=0.1, accept_increase=2.0, second_order=False)


def fddp(disc: Discretization, u0, x_guess=None, max_iter: int = 100, tol: float = 1e-10,
         callback=None, progress: bool = False, **options) -> OptimizeResult:
    """Feasibility-driven DDP (Mastalli et al. 2020; beyond the paper): multiple shooting
    on the Euler map of eq. (15), ``k = 1``, started from a guess of the *states*.

    The iterate is a pair of shooting nodes ``x(0..N)`` and controls ``u(0..N-1)`` with
    gaps ``d(i+1) = x(i) + tau phi(x(i), u(i), t_i) - x(i+1)``. The backward sweep of
    :func:`ilqr` takes each node's value gradient at the end of its incoming gap
    (``V_x += V_xx d``); the forward pass
    ``u = ubar + alpha k + K (x - xbar)``, ``x(i+1) = x(i) + tau phi - (1 - alpha) d(i+1)``
    shrinks every gap by the factor ``1 - alpha``, so a full step (``alpha = 1``) makes
    the iterate feasible, a rollout of its controls, and from then on it is iLQR with
    FDDP's acceptance test. The cost of an infeasible iterate is the multiple-shooting
    cost ``sum_i tau F(x(i), u(i), t_i) + Phi(x(N))`` at the nodes.

    Parameters
    ----------
    x_guess : array (N+1, n_x), optional
        Initial shooting nodes (row 0 is replaced by ``x0``). None: the rollout of ``u0``
        (then this is iLQR with FDDP's line search).
    u0, max_iter, tol, callback, progress
        As :func:`ilqr`; box bounds ``Problem(u_bounds=...)`` are honoured as there (box
        QP per step, clamped forward pass). The callback's ``J`` is the iterate's cost
        (multiple-shooting while gaps remain), its ``grad_norm`` NaN while gaps remain.
    **options
        ``accept`` (0.1), ``accept_increase`` (2), ``second_order`` (False: the
        Gauss–Newton sweep of :func:`ilqr`, as Crocoddyl's FDDP; True: that of
        :func:`ddp`, with the dynamics' second derivatives weighted by the gap-corrected
        ``V_x``; ``"newton"``: that of :func:`newton`, weighted by the adjoint's costates
        along the nodes, the multipliers of the multiple-shooting Lagrangian) and iLQR's
        ``gtol``, ``mu0``, ``mu_min``, ``mu_max``, ``mu_factor``, ``max_halvings``.

    Returns
    -------
    OptimizeResult
        ``method="fddp"``. ``u`` the last iterate's controls, ``states`` and ``cost``
        those of their rollout (``disc.simulate``/``disc.cost``: the true cost, also when
        gaps remain, which the message then says, with ``status`` no better than
        ``max_iter``/``no_progress``). ``history`` as :func:`ilqr`'s, plus ``gap`` (the
        largest absolute gap of each iterate; ``cost`` the iterate's cost as above).
        Converged only when feasible, by the tests of :func:`ilqr`.
    """
    o = _options(disc, max_iter, tol, options, FDDP_DEFAULTS, "'fddp'")
    for name in ("accept", "accept_increase"):
        v = o[name]
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) \
                or not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite float > 0, got {v!r}")
    if not o["accept"] < 1:
        raise ValueError(f"accept must be in (0, 1), got {o['accept']!r}")
    so = o["second_order"]
    if not (isinstance(so, (bool, np.bool_)) or so == "newton"):
        raise ValueError(f"second_order must be True, False or 'newton', got {so!r}")
    u = _bounds.project(disc.check_u(u0), disc.u_lower, disc.u_upper).copy()
    model = Model(disc, "newton" if isinstance(so, str) else bool(so))
    if x_guess is None:
        try:
            tr = disc.trajectory(u)
        except NonFiniteError as exc:
            raise NonFiniteError(f"u0 gives a non-finite cost: {exc}") from exc
        GAP = None
    else:
        X = np.asarray(x_guess, dtype=np.float64) if not isinstance(x_guess, bool) else None
        if X is None or X.shape != (disc.N + 1, disc.n_x):
            raise ValueError(f"x_guess must be an array of shape (N+1, n_x) = "
                             f"({disc.N + 1}, {disc.n_x}) of shooting nodes, got "
                             f"{getattr(X, 'shape', type(x_guess).__name__)}")
        if not np.all(np.isfinite(X)):
            raise ValueError("x_guess must be finite, got NaN or inf entries")
        X = np.array(X, order="C")
        X[0] = disc.problem.x0
        try:
            disc.trajectory(u)      # the first pass: the Discretization's checks of u0
        except NonFiniteError:
            pass                    # a rollout may diverge where the nodes do not
        got = model.nodes(X, u)
        if got is None:
            raise NonFiniteError("x_guess with u0 gives a non-finite slope or cost at a node")
        tr, GAP = got
        if not np.any(GAP != 0.0):
            GAP = None
    model.set_gaps(GAP)
    if not model.linearize(tr):
        raise NonFiniteError("the start gives non-finite Jacobians or Hessians")
    feasible = GAP is None
    J, n_eval = tr.cost, 1

    def gap_of():
        return 0.0 if model.GAP.shape[0] == 0 else float(np.max(np.abs(model.GAP)))

    def grad_norm():
        return float(np.linalg.norm(model.projected_gradient())) if feasible else np.nan

    gn = grad_norm()
    g_ref = gn                               # |g| at the first feasible iterate
    mu = _Mu(o["mu0"], o["mu_min"], o["mu_max"], o["mu_factor"])
    rec = Record(tr.u.ravel(), J, gn, extra=("reg", "gap"), reg=mu.mu, gap=gap_of())
    floor = -DIVERGENCE_FACTOR * max(abs(J), 1.0)
    alphas = 0.5 ** np.arange(o["max_halvings"] + 1)
    bar = progress_bar(progress, max_iter, "fddp")
    status, message, it = Status.MAX_ITER, f"reached max_iter = {max_iter}", 0

    def mu_floor():
        return (np.max(np.abs(model.G)) / (disc.tau * max(1.0, np.max(np.abs(model.tr.u)))))

    def regularised_sweep():
        while not model.sweep(mu.mu):
            if not mu.increase(mu_floor()):
                return False
        return True

    def stop_test(it):
        if not feasible:
            return None
        if gn == 0.0:
            return Status.CONVERGED, (f"converged: the (projected) gradient is exactly zero "
                                      f"after {it} iterations, the gaps closed")
        if o["gtol"] > 0 and gn <= o["gtol"] * g_ref:
            return Status.CONVERGED, (f"converged: |g| <= {o['gtol']:g} |g| of the first "
                                      f"feasible iterate after {it} iterations")
        pred = -(model.dV[0] + model.dV[1])
        if pred <= tol * abs(J) and (mu.mu <= o["mu_min"] or gn <= np.sqrt(tol) * g_ref):
            return Status.CONVERGED, (f"converged: predicted decrease {pred:.3g} <= {tol:g} "
                                      f"|J| after {it} iterations, the gaps closed")
        return None

    swept = regularised_sweep()
    for it in range(1, max_iter + 1):
        if not swept:
            status, message = Status.NO_PROGRESS, (
                f"stopped after {it - 1} iterations: Q_uu not positive definite up to "
                f"mu = {o['mu_max']:g}")
            it -= 1
            break
        stop = stop_test(it - 1)
        if stop:
            (status, message), it = stop, it - 1
            break
        mu_used = mu.mu
        # predicted decrease alpha (d0 + alpha d1 / 2), Crocoddyl's form, with the gaps' terms
        dV = model.dV
        dg, dq = -dV[0] - dV[2], -2.0 * dV[1] + dV[3]
        slope = model.slope() if feasible else -np.inf
        accepted = None
        for alpha in alphas if slope < 0.0 else ():
            tr_new = model.trial(alpha)
            if tr_new is None:
                continue
            n_eval += 1
            if feasible:        # iLQR's test (Armijo on the closed-loop slope)
                ok = tr_new.cost < J and tr_new.cost - J <= o["armijo"] * alpha * slope
            else:
                dx = tr_new.x - model.tr.x
                dv = -float(np.einsum("ir,irc,ic->", model.GAP, model.VXX, dx))
                d0, d1 = dg + dv, dq - 2.0 * dv
                expected = alpha * (d0 + 0.5 * alpha * d1)
                actual = J - tr_new.cost
                ok = actual > (o["accept"] if expected > 0.0 else o["accept_increase"]) \
                    * expected
            if ok:
                accepted = alpha
                break
        bar.update(1)
        if accepted is not None:
            was = model.GAP
            if feasible or accepted == 1.0:
                new_gap = None
            else:
                # the gaps left, recomputed at the new nodes (about (1 - alpha) of the old)
                X, F = tr_new.x, tr_new.f
                new_gap = np.zeros_like(X)
                new_gap[1:] = (X[:-1] + disc.tau * F[:-1]) - X[1:]
            model.set_gaps(new_gap)
            if not model.linearize(tr_new):
                model.set_gaps(was if was.shape[0] else None)
                accepted = None
                if not model.linearize(tr):
                    status, message = Status.NON_FINITE, (
                        f"stopped at iteration {it}: the derivatives became non-finite")
                    rec.add(J, np.nan, np.nan, np.nan, False, reg=mu_used, gap=gap_of())
                    break
        if accepted is None:
            rec.add(J, gn, np.nan, np.nan, False, reg=mu_used, gap=gap_of())
            if not mu.increase(mu_floor()):
                status, message = Status.NO_PROGRESS, (
                    f"stopped at iteration {it}: no step was accepted up to "
                    f"mu = {o['mu_max']:g}")
                break
            swept = regularised_sweep()
            continue
        tr, J = tr_new, tr_new.cost
        if not feasible and model.GAP.shape[0] == 0:
            feasible = True
            gn = grad_norm()
            g_ref = gn
        else:
            gn = grad_norm()
        rec.add(J, gn, accepted, np.nan, True, reg=mu_used, gap=gap_of())
        bar.set_postfix(J=f"{J:.10g}", refresh=False)
        if J < floor:
            status, message = Status.DIVERGED, (
                f"diverged at iteration {it}: J = {J:.3g} < -{DIVERGENCE_FACTOR:g} max(|J0|, 1)")
            break
        if accepted >= 0.5:
            mu.decrease()
        elif accepted < 0.125:
            mu.increase(mu_floor())
        if callback is not None and callback(it, tr.u.copy(), J, gn):
            status, message = Status.CALLBACK, f"stopped by callback at iteration {it}"
            break
        swept = regularised_sweep()
    else:
        if swept:
            stop = stop_test(max_iter)
            if stop:
                status, message = stop
    bar.close()
    u_end = tr.u.copy()
    if not feasible:
        message += (f"; the gaps between shooting nodes did not close (max |gap| = "
                    f"{gap_of():.3g}): cost and states are those of the rollout of u")
        if status == Status.CONVERGED:        # never claimed while infeasible
            status = Status.MAX_ITER
    if feasible:
        states, cost = tr.x.copy(), tr.cost
    else:
        try:
            rollout = disc.trajectory(u_end)
            states, cost = rollout.x, rollout.cost
        except NonFiniteError:
            states, cost = tr.x.copy(), np.inf
            message += "; that rollout is not finite (states: the shooting nodes)"
    return OptimizeResult(u=u_end, states=states, cost=float(cost), success=status.success,
                          status=status, message=message, n_iter=it, n_eval=n_eval,
                          method="fddp", history=rec.as_dict(), eta0=float("nan"))
