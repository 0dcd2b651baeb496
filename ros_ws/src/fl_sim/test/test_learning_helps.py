"""The headline in closed loop: on the paper's task the learning controller tracks several times
better than nominal FL, and its f is the mismatch the arm really has.

In process (fl_sim.composition, the graph's lockstep reference, bit for bit), 8 s on the default
arm (seed 0), errors over the last 2 s: between the first fit's model (in use from 4 s) and the
refit's. Measured when written: median ρ 0.08 over the moving joints (worst 0.51, joint 1),
compensation error 3.3 %. The bounds leave room for tuning and fail when the learning breaks
(checked by hand when written: f queried with q̇ = 0, median ρ 1.03; with the joints reversed,
0.90 and a compensation error of 100 %; no learning, 1). They do not catch f queried with
q̈ = 0 (median ρ 0.15): on this task (M − M̂) q̈ is a small part of the mismatch.
"""

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from fl_learning.settings import LearningSettings
from fl_sim.study import ratios, run

SECONDS, LAST = 8.0, 2.0


@pytest.fixture(autouse=True)
def single_blas_thread():
    with threadpool_limits(1):
        yield


def test_learning_beats_nominal_fl_by_a_factor_of_three_and_learns_the_true_mismatch():
    nominal = run(LearningSettings(gp='none'), 0, SECONDS, LAST)
    learned = run(LearningSettings(), 0, SECONDS, LAST)
    rho = ratios(learned, nominal)
    print(f'ρ per moving joint {np.round(rho, 3)}, compensation error '
          f'{100 * learned.compensation_error:.1f} %')
    assert np.median(rho) <= 1 / 3
    assert rho.max() < 1.0   # no joint worse than without learning
    assert learned.compensation_error <= 0.15
