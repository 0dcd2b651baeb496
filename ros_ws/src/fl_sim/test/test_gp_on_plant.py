"""The online learner on the simulated iiwa 7's real mismatch (issue 4's accuracy requirement).

The paper's task (joints 1-6 sinusoids, joint 7 at rest) under nominal FL without compensation,
on the fl_sim plant (20 % parameter deviation + friction, RK4): 10 s of samples (eq. 12) are
offered to the default learner in time order (fits due at 2 s and 7 s), except every fifth 200 ms
block, which is held out.
After the 10 s, the held-out RMSE of every joint must be ≤ 10 % of that joint's target RMS.

It lives in fl_sim's tests because it needs the plant (fl_sim depends on fl_learning, not the
reverse).
"""

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from fl_learning.gp import LearnerConfig, OnlineLearner
from fl_learning.robot_model import RobotModel
from fl_mpc.reference import SinusoidalReference
from fl_learning.controller import CompensatedFL
from fl_sim.closed_loop import PdTracking, run_closed_loop
from fl_sim.description import iiwa7_urdf
from fl_sim.plant import Plant, PlantConfig

SECONDS = 10.0
BLOCK = 200   # samples per held-out block


@pytest.fixture(autouse=True)
def single_blas_thread():
    with threadpool_limits(1):
        yield


def test_held_out_rmse_is_within_ten_percent_of_the_target_after_ten_seconds():
    nominal = RobotModel.from_urdf_string(iiwa7_urdf())
    task = PdTracking(SinusoidalReference.paper_task())
    q0, qd0, _ = task.reference.sample(0.0)
    plant = Plant(nominal, PlantConfig(initial_q=q0, initial_qd=qd0))
    log = run_closed_loop(plant, CompensatedFL(nominal), None, task, int(SECONDS / plant.config.period))
    inputs = np.hstack([log.q_measured, log.qd_measured, log.qdd_gramian])
    targets = log.target
    limits = nominal.limits
    scales = np.concatenate([(limits.position_upper - limits.position_lower) / 2, limits.velocity,
                             np.full(nominal.n, 10.0)])
    learner = OnlineLearner(nominal.n, scales, LearnerConfig())
    held_out = (np.arange(len(inputs)) // BLOCK) % 5 == 4
    for x, y in zip(inputs[~held_out], targets[~held_out]):
        assert learner.absorb(x, y).accepted
        if learner.fit_due:
            learner.fit_now()
    assert learner.counters.fits == 2 and learner.model.size <= learner.model.capacity
    error = learner.predict_batch(inputs[held_out]) - targets[held_out]
    rmse = np.sqrt(np.mean(error**2, axis=0))
    rms = np.sqrt(np.mean(targets[held_out]**2, axis=0))
    assert np.all(rmse <= 0.1 * rms), rmse / rms
