"""A SIGINT that arrives while OSQP solves reaches the process's own handler."""

import os
import signal
import threading

import numpy as np
import osqp
import scipy.sparse as sparse

from fl_mpc.mpc import solve_passing_interrupts


def slow_solver(n: int = 3000) -> osqp.OSQP:
    """A random box-constrained QP at tolerances that keep OSQP busy for seconds."""
    rng = np.random.default_rng(0)
    half = sparse.random(n, n, density=0.002, random_state=0)
    solver = osqp.OSQP()
    solver.setup((half @ half.T + sparse.eye(n)).tocsc(), rng.normal(size=n),
                 sparse.vstack([sparse.eye(n), sparse.random(n, n, density=0.002, random_state=1)]).tocsc(),
                 -np.ones(2 * n), np.ones(2 * n), verbose=False, max_iter=10**6, eps_abs=1e-14,
                 eps_rel=1e-14)
    return solver


def test_a_sigint_during_a_solve_is_raised_again_after_it():
    received = []
    previous = signal.signal(signal.SIGINT, lambda number, frame: received.append(number))
    try:
        solver = slow_solver()
        timer = threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT))
        timer.start()
        result = solve_passing_interrupts(solver)
        timer.join()
        assert result.info.status_val == osqp.SolverStatus.OSQP_SIGINT   # OSQP took it
        assert received == [signal.SIGINT]                                 # and so did we
    finally:
        signal.signal(signal.SIGINT, previous)
