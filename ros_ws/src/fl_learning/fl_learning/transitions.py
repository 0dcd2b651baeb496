"""Pairing of consecutive states with the command applied between them (dataset node, no ROS).

A learning sample (eq. 12) needs, for the step [t_k, t_{k+1}): the measured states x_k and x_{k+1},
and the q̈_d,k and f_k of the command the drive really applied over that step. The three arrive on
different topics and, in realtime, the applied command may be an older one (the drive holds the last
command it received). The drive says which command it applied (``AppliedCommand.command_stamp``), so
the pairing is by stamps, never by arrival order:

    transition k  =  state(t_k) + state(t_k + T) + applied(t_k) + command(applied.command_stamp)

A transition is emitted as soon as its four parts are present. Parts that can no longer complete a
transition (older than ``horizon_ns`` behind the newest state) are dropped and counted by reason,
every ``PRUNE_EVERY`` steps (a pass over all parts per state cost more than pairing it).
All stamps are integer nanoseconds.
"""

from collections import Counter
from dataclasses import dataclass
from typing import Dict, List, Optional

import numpy as np

PRUNE_EVERY = 50   # [steps] between passes dropping parts beyond the horizon


@dataclass(frozen=True)
class State:
    """Measured state at ``stamp`` [ns]: q [rad], q̇ [rad/s]."""

    stamp: int
    q: np.ndarray
    qd: np.ndarray


@dataclass(frozen=True)
class Command:
    """The learning-relevant part of a torque command answering the state at ``stamp``: its
    q̈_d [rad/s²], f and τ [N m]."""

    stamp: int
    qdd_desired: np.ndarray
    compensation: np.ndarray
    effort: np.ndarray


@dataclass(frozen=True)
class Applied:
    """What the drive applied over the step starting at ``stamp``; ``command_stamp`` None = hold."""

    stamp: int
    command_stamp: Optional[int]   # None: the hold command
    saturated: bool


@dataclass(frozen=True)
class Transition:
    """x_k → x_{k+1} under ``command``; ``usable`` is False when Y would not be the mismatch."""

    start: State
    end: State
    command: Optional[Command]
    usable: bool
    reason: str

    @property
    def stale(self) -> bool:
        """The command applied answers an older state than the transition's start (realtime:
        the drive held it): its q̈_d and f were computed for that state, not for x_k."""
        return self.command is not None and self.command.stamp != self.start.stamp


class TransitionPairer:
    """Collects states, commands and applied-command reports; emits complete transitions."""

    def __init__(self, period_ns: int, horizon_ns: int) -> None:
        if period_ns <= 0 or horizon_ns < period_ns:
            raise ValueError(f'need 0 < period_ns <= horizon_ns, got {period_ns}, {horizon_ns}')
        self.period_ns = period_ns
        self.horizon_ns = horizon_ns
        self._states: Dict[int, State] = {}
        self._commands: Dict[int, Command] = {}
        self._applied: Dict[int, Applied] = {}
        self._newest = -1
        self._next_prune = 0
        self.dropped: Counter = Counter()
        self.emitted = 0

    def add_state(self, state: State) -> List[Transition]:
        self._states[state.stamp] = state
        self._newest = max(self._newest, state.stamp)
        ready = self._try(state.stamp - self.period_ns) + self._try(state.stamp)
        self._prune()
        return ready

    def add_command(self, command: Command) -> List[Transition]:
        self._commands[command.stamp] = command
        return [t for a in list(self._applied.values()) if a.command_stamp == command.stamp
                for t in self._try(a.stamp)]

    def add_applied(self, applied: Applied) -> List[Transition]:
        self._applied[applied.stamp] = applied
        return self._try(applied.stamp)

    def _try(self, stamp: int) -> List[Transition]:
        start, end = self._states.get(stamp), self._states.get(stamp + self.period_ns)
        applied = self._applied.get(stamp)
        if start is None or end is None or applied is None:
            return []
        if applied.command_stamp is None:
            transition = Transition(start, end, None, False, 'hold command (no controller command applied)')
        else:
            command = self._commands.get(applied.command_stamp)
            if command is None:
                return []
            if applied.saturated:
                transition = Transition(start, end, command, False, 'torque saturated over the step')
            else:
                transition = Transition(start, end, command, True, '')
        del self._applied[stamp]
        del self._states[stamp]
        self.emitted += 1
        if not transition.usable:
            self.dropped[transition.reason] += 1
        return [transition]

    def _prune(self) -> None:
        if self._newest < self._next_prune:
            return
        self._next_prune = self._newest + PRUNE_EVERY * self.period_ns
        oldest = self._newest - self.horizon_ns
        for name, table in (('state', self._states), ('command', self._commands),
                            ('applied report', self._applied)):
            stale = [stamp for stamp in table if stamp < oldest]
            for stamp in stale:
                del table[stamp]
            # The start state of the newest transition is kept; a stale command may still be
            # applied (held) later in realtime, so only count states and reports as dropped.
            if stale and name != 'command':
                self.dropped[f'unpaired {name}'] += len(stale)
