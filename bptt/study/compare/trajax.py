"""bptt's iLQR beside trajax's iLQR (JAX, google/trajax) on the oscillator chain (beyond the paper).

    taskset -c 0 python -m bptt.study.compare.trajax --N 2000 8000 --repeats 7

Needs ``jax`` and a copy of google/trajax installed next to it (``pip install
--no-deps <trajax checkout>``; the ``trajax`` on the package index is an
unrelated project); without them this exits with a message saying so. Not part
of the tests or the book, which read its numbers from a stored JSON if at all.

The problem is :func:`bptt.examples.oscillator_chain` on ``N`` explicit Euler
steps, typed in again in ``jax.numpy``: trajax's ``dynamics(x, u, t)`` is the
Euler map ``x + tau phi(x, u, t tau)`` and its ``cost(x, u, t)`` is
``tau F(x, u, t tau)`` for ``t < N`` and ``Phi(x)`` at ``t = N`` (trajax pads
the controls and calls the cost at ``t = N`` too). Before timing, trajax's cost
of a random control is checked against ``Discretization.cost``.

trajax's ``ilqr`` runs its whole loop inside one jitted call, so there is no
per-iteration clock: the time to ``rtol`` of the best cost is that of the call
with ``maxiter = k`` for the smallest ``k`` whose result gets there (stopping
tests disabled, so it runs exactly ``k`` iterations), jitted as a whole and
compiled before timing (trajax's ``ilqr`` called directly recompiles on every
call); JAX in float64 (``jax_enable_x64``); bptt with ``threads=1``;
medians of interleaved repeats.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

__all__ = ["have_trajax", "chain_functions", "compare", "main"]


def have_trajax():
    """jax and google/trajax importable?"""
    try:
        import jax  # noqa: F401
        from trajax import optimizers  # noqa: F401
    except ImportError:
        return False
    return True


def chain_functions(N, tf=6.0, n_pendulums=9):
    """``(cost, dynamics)`` of the chain in trajax's convention (see the module docstring)."""
    import jax.numpy as jnp
    tau = tf / N
    n = n_pendulums

    def phi(x, u, t):
        q, v = x[0::2], x[1::2]
        acc = -jnp.sin(q) - 0.1 * v * (1.0 + q * q)
        acc = acc.at[1:].add(0.5 * jnp.tanh(q[:-1] - q[1:]))
        acc = acc.at[:-1].add(0.5 * jnp.tanh(q[1:] - q[:-1]))
        acc = acc.at[0].add(u[0]).at[n - 1].add(u[1] * jnp.exp(-0.1 * t))
        return jnp.stack([v, acc], axis=1).ravel()

    def dynamics(x, u, t):
        return x + tau * phi(x, u, t * tau)

    def cost(x, u, t):
        running = tau * (0.01 * (u[0] * u[0] + u[1] * u[1]) + jnp.sum(x[0::2] ** 2))
        return jnp.where(t == N, 10.0 * jnp.dot(x, x), running)
    return cost, dynamics


def compare(Ns=(2000, 8000), repeats=7, rtol=1e-6, max_k=30, out=print):
    """bptt iLQR and trajax iLQR on the chain for each ``N``; returns the rows."""
    import jax
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    from trajax import optimizers

    from ... import examples
    from ...discrete import discretize
    from .casadi import trace_bptt
    rows = []
    for N in Ns:
        pr = examples.oscillator_chain()
        d = discretize(pr, N, order=1, threads=1)
        cost, dyn = chain_functions(N)
        x0 = jnp.asarray(pr.x0)
        u_r = np.random.default_rng(0).standard_normal((N, 2))
        J_tr = float(optimizers.evaluate(cost, optimizers.rollout(dyn, jnp.asarray(u_r), x0),
                                         jnp.pad(jnp.asarray(u_r), ((0, 1), (0, 0)))).sum())
        J_b = d.cost(u_r)
        out(f"\nchain, N = {N}: cost of a random control, trajax {J_tr:.17g} vs bptt {J_b:.17g} "
            f"(relative {abs(J_tr - J_b) / abs(J_b):.1e})")
        u0 = np.zeros((N, 2))

        solvers = {}

        def run_trajax(k):
            # one jitted function per k: trajax's ilqr wraps cost and dynamics anew on every
            # call, so calling it directly recompiles each time
            if k not in solvers:
                solvers[k] = jax.jit(lambda U, k=k: optimizers.ilqr(
                    cost, dyn, x0, U, maxiter=k, grad_norm_threshold=0.0, alpha_min=1e-12))
                solvers[k](jnp.asarray(u0))[2].block_until_ready()      # compile, untimed
            res = solvers[k](jnp.asarray(u0))
            res[2].block_until_ready()
            return res

        bt = trace_bptt(d, u0, "ilqr", max_iter=200)         # warm numba, and the best cost
        J_best = float(np.min(bt["cost"]))
        k_hit, J_k = None, None
        for k in range(1, max_k + 1):
            res = run_trajax(k)
            J_k = d.cost(np.array(res[1]))      # a writeable copy of the JAX array
            J_best = min(J_best, J_k)
            if J_k <= J_best + rtol * abs(J_best):
                k_hit = k
                break
        target = J_best + rtol * abs(J_best)
        t_b, t_t, k_b = [], [], None
        for _ in range(repeats):
            tr = trace_bptt(d, u0, "ilqr", target=target, max_iter=200)
            hit = np.nonzero(tr["cost"] <= target)[0]
            if hit.size:
                k_b = int(tr["iteration"][hit[0]])
                t_b.append(float(tr["time"][hit[0]]))
            if k_hit is not None:
                ts = time.perf_counter()
                run_trajax(k_hit)
                t_t.append(time.perf_counter() - ts)
        for lab, k, ts, J in (("bptt iLQR", k_b, t_b, float(np.min(bt["cost"]))),
                              ("trajax iLQR", k_hit, t_t, J_k)):
            row = {"problem": "chain", "N": N, "method": lab, "iterations": k,
                   "seconds": float(np.median(ts)) if ts else None,
                   "per_iteration": float(np.median(ts)) / k if ts and k else None,
                   "seconds_all": ts, "final_cost": J, "J_best": J_best, "repeats": repeats}
            rows.append(row)
            s = "not reached" if not ts else (f"{k} it, {row['seconds']:.4f} s "
                                              f"({row['per_iteration']:.4f} s/it)")
            out(f"  {lab:<14}{s}   J {J:.15g}")
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m bptt.study.compare.trajax",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--N", type=int, nargs="*", default=[2000, 8000])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--rtol", type=float, default=1e-6)
    ap.add_argument("--json", default=None, help="write the rows to this file")
    a = ap.parse_args(argv)
    if not have_trajax():
        raise SystemExit("this comparison needs jax and google/trajax (pip install jax; "
                         "pip install --no-deps <a checkout of google/trajax>)")
    import jax
    aff = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else "?"
    print(f"jax {jax.__version__}; CPUs {aff}; median of {a.repeats} interleaved repeats")
    rows = compare(tuple(a.N), a.repeats, a.rtol)
    if a.json:
        tmp = a.json + ".tmp"
        with open(tmp, "w") as fh:
            json.dump({"jax": jax.__version__, "cpus": aff, "rows": rows}, fh, indent=1)
        os.replace(tmp, a.json)


if __name__ == "__main__":
    main()
