"""The node graph's modules composed in one process, with the nodes' default settings.

Plant (fl_sim.plant), FL controller (fl_learning.controller) with the GP learner's model versions
(fl_learning.learning), Gramian dataset (fl_sim.closed_loop) and pipelined MPC on the reference preview (fl_mpc.settings), run in
lockstep by :func:`fl_sim.closed_loop.run_closed_loop`. A lockstep graph run with the same
parameters produces the same ``/joint_states`` (tests/test_graph.py) — this is its reference,
and the in-process ceiling of ``scripts/bench graph``.
"""

import dataclasses
from dataclasses import dataclass, field
from typing import Callable, Tuple

import numpy as np

from fl_learning.controller import CompensatedFL, Compensator
from fl_learning.robot_model import RobotModel
from fl_learning.settings import LearningSettings, build_learner
from fl_mpc.reference import Reference, SinusoidalReference
from fl_mpc.settings import PlannedAccelerations, PlannerSettings, build_planner
from fl_sim.closed_loop import ClosedLoopLog, run_closed_loop
from fl_sim.description import iiwa7_urdf
from fl_sim.plant import Plant, PlantConfig


def task_start(reference: Reference) -> Tuple[np.ndarray, np.ndarray]:
    """(q_d(0), q̇_d(0)): the state the arm starts in, on the task [rad, rad/s]."""
    q, qd, _ = reference.sample(0.0)
    return q, qd


def on_task(config: PlantConfig, reference: Reference) -> PlantConfig:
    """``config`` with the arm starting at rest where ``reference`` starts (as fl_graph does)."""
    q, qd = task_start(reference)
    return dataclasses.replace(config, initial_q=q, initial_qd=qd)


@dataclass(frozen=True)
class Composition:
    """What to run; every default is the corresponding fl_graph default (node defaults, the arm
    starting on the paper's task)."""

    plant: PlantConfig = field(default_factory=lambda: on_task(PlantConfig(), SinusoidalReference.paper_task()))
    learning: LearningSettings = field(default_factory=LearningSettings)
    planner: PlannerSettings = field(default_factory=PlannerSettings)
    reference: Reference = field(default_factory=SinusoidalReference.paper_task)


def run_in_process(composition: Composition, steps: int, nominal: RobotModel | None = None,
                   compensator: Callable[[Plant], Compensator] | None = None) -> ClosedLoopLog:
    """Run ``steps`` plant periods of ``composition``; fits run synchronously, in schedule order.

    :param nominal: the a priori model (default: the shipped iiwa 7 URDF, as the plant node).
    :param compensator: makes the f of eq. (10) from the plant instead of the learner of
        ``composition.learning`` (e.g. fl_sim.oracle.OracleCompensation).
    """
    nominal = nominal or RobotModel.from_urdf_string(iiwa7_urdf())
    plant = Plant(nominal, composition.plant)
    settings = composition.learning
    if compensator is None:
        controller, learner = CompensatedFL(nominal), build_learner(nominal, settings)
    else:
        controller, learner = CompensatedFL(nominal, compensator(plant)), None
    planner = build_planner(nominal.limits, composition.planner)
    period_ns = round(composition.plant.period * 1e9)
    accelerations = PlannedAccelerations(planner, composition.reference, composition.planner, period_ns)
    return run_closed_loop(plant, controller, learner, accelerations, steps, settings.sample_window)
