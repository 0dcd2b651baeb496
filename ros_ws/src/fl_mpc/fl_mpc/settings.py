"""The planner as the mpc node runs it: settings (the node's parameter defaults) and builders.

Both the mpc node and the in-process composition (fl_sim.closed_loop) build their planner here,
so they plan with the same limits, weights and horizon; :class:`PlannedAccelerations` is the
lockstep schedule of q̈_d the mpc and controller nodes realise together, for the in-process loop.
"""

from dataclasses import dataclass, field
from typing import Dict, List

import numpy as np

from fl_learning.robot_model import JointLimits
from fl_mpc.limits import MpcLimits
from fl_mpc.mpc import Mpc, MpcConfig
from fl_mpc.pipeline import PipelinedPlanner, PlanCommand
from fl_mpc.preview import PreviewWindow
from fl_mpc.qp import MpcWeights
from fl_mpc.reference import Reference


@dataclass(frozen=True)
class PlannerSettings:
    """MPC period, horizon, cost and bounds; the preview the reference sends for it."""

    rate: float = 200.0                  # plans per sim second [Hz]
    horizon: int = 20                    # N steps
    weights: MpcWeights = field(default_factory=MpcWeights)
    acceleration_limit: float = 100.0    # hard |q̈_d| bound [rad/s²], eq. (28)
    limit_margin: float = 0.05           # fraction of the URDF ranges kept free (soft bounds)
    preview_points: int = 25             # reference points per preview (≥ horizon + lead + 1)
    lead: int = 1                        # periods from a plan's state to its first period

    @property
    def period_ns(self) -> int:
        return round(1e9 / self.rate)


def mpc_limits(limits: JointLimits, settings: PlannerSettings) -> MpcLimits:
    """Eqs. (26)-(28) from the robot's URDF limits and the settings."""
    return MpcLimits.from_ranges(limits.position_lower, limits.position_upper, limits.velocity,
                                 np.full(limits.velocity.shape, settings.acceleration_limit),
                                 settings.limit_margin)


def build_planner(limits: JointLimits, settings: PlannerSettings) -> PipelinedPlanner:
    """The pipelined MPC of ``settings`` for a robot with ``limits``.

    :raises ValueError: on inconsistent limits or settings.
    """
    if settings.preview_points < settings.horizon + settings.lead + 1:
        raise ValueError(f'preview_points ({settings.preview_points}) must cover the horizon plus '
                         f'the pipeline: at least {settings.horizon + settings.lead + 1}')
    config = MpcConfig(period=settings.period_ns * 1e-9, horizon=settings.horizon,
                       weights=settings.weights)
    return PipelinedPlanner(Mpc(mpc_limits(limits, settings), config), lead=settings.lead)


class PlannedAccelerations:
    """q̈_d for every plant step as the mpc and controller nodes realise it in lockstep.

    At every plant step k whose stamp t_k = k T is a multiple of the MPC period, the planner
    plans from the measured state with the reference preview sampled as the reference node
    samples it (fl_mpc.preview); before the first plan the committed input is zero. The step's
    q̈_d is the command valid at t_k. A callable ``(k, t, q, q̇) -> q̈_d``.
    """

    def __init__(self, planner: PipelinedPlanner, reference: Reference, settings: PlannerSettings,
                 plant_period_ns: int) -> None:
        self.planner = planner
        self.reference = reference
        self.settings = settings
        self.plant_period_ns = plant_period_ns
        self._valid: Dict[int, np.ndarray] = {}   # valid_from [ns] -> q̈_d
        self.commands: List[PlanCommand] = []

    def __call__(self, k: int, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        stamp, period = k * self.plant_period_ns, self.settings.period_ns
        if stamp % period == 0:
            if not self._valid:   # the committed initial input, over the lead
                self._valid.update((stamp + i * period, np.zeros(q.shape))
                                   for i in range(self.settings.lead))
            window = PreviewWindow.sample(self.reference, stamp, period, self.settings.preview_points)
            command = self.planner.plan(stamp * 1e-9, q, qd, window.lookup)
            self.commands.append(command)
            self._valid[stamp + self.settings.lead * period] = command.qdd
        return self._valid[stamp - stamp % period]
