"""The oracle compensation (fl_sim.oracle): exact FL at the start of every step."""

import numpy as np

from fl_learning.settings import LearningSettings
from fl_sim.composition import Composition, run_in_process
from fl_sim.oracle import OracleCompensation


def test_with_the_true_mismatch_the_arm_starts_every_step_at_the_planned_acceleration():
    log = run_in_process(Composition(learning=LearningSettings(gp='none')), 300,
                         compensator=OracleCompensation)
    assert np.abs(log.compensation - log.mismatch_torque).max() < 1e-9
    scale = np.abs(log.qdd_desired).max()
    assert np.abs(log.qdd_start - log.qdd_desired).max() < 1e-9 * scale
    nominal = run_in_process(Composition(learning=LearningSettings(gp='none')), 300)
    assert np.abs(nominal.qdd_start - nominal.qdd_desired).max() > 0.1 * scale
