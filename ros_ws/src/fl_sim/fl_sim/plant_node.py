"""plant: the simulated arm (fl_sim.plant) at 1 kHz behind ROS topics.

Publishes ``/joint_states`` (measured q, q̇; effort = torque applied, for logging only) every
step, the same state every ``throttle_period`` on ``/joint_states_throttle`` (for nodes that
need fewer, such as the 200 Hz MPC), ``/fl_sim/applied_command`` (what the drive did over each
step: the command it applied, the states it measured at the step's start and end, the torque; the
dataset learns from these alone) and ``/fl_sim/ground_truth`` (evaluation only) in batches of
``batch_period``, ``/clock`` (sim time t_k = k T, every ``clock_period``), latched
``/robot_description`` (the *nominal* URDF) and ``/fl_sim/plant_status``; takes
``/fl/torque_command``. Message stamps are sim time in both modes; the loop's messages are
encoded and decoded by fl_learning.wire.

Modes:

* ``lockstep``: publish x_k, wait for the TorqueCommand answering it (stamp t_k), step, repeat.
  The run is finished when the command answering the last state x_N has arrived (it is not
  applied), so every state of a run is answered before the graph is stopped. Deterministic; a
  controller that does not answer within ``command_timeout`` (wall seconds) stops the plant with
  an error naming the topic and its publishers (exit status 1).
* ``realtime``: one step per wall period, the wall clock kept: a period that overran is made up
  by the next steps starting early, at most ``catch_up_speed`` times as fast as the clock (the
  steps that start late are counted as deadline misses; fl_sim.wall_schedule). Making up at once
  ran the loop faster than its planner (measured: plans 30 ms late in sim time after a 17 ms
  start-up lag, the arm at its velocity limit within 0.1 s); at 1.1 a 20 ms lag is made up in
  0.2 s. The clock starts once the
  command answering x_0 has arrived (within ``command_timeout``). At tick k the plant
  publishes x_k, waits until ``command_deadline`` into the period for the command answering
  it, and otherwise applies the newest one it has (counted as late); it takes its commands
  newest first (a history of one). The nodes sharing its process are served inside its
  schedule, between the ticks. It applies the safe hold command τ = ĝ(q) − M̂(q) q̇ / t_b
  (nominal gravity, braking to rest in ``hold_braking_time`` with the nominal inertia,
  saturated; fl_sim.safe_hold) instead, counts the step as held and says so, when it has
  had no command for ``command_timeout``, or when the newest one answers a
  state more than ``max_command_age`` old: a torque computed for where the arm was then is no
  longer safe to apply (docs/architecture.md, Realtime).

Torques beyond the effort limits are saturated, counted and reported (AppliedCommand.saturated,
PlantStatus.steps_saturated, the log) — never silently. Invalid commands never reach the arm.

The joints' position limits are hard stops (fl_sim.plant), and the drive's safety monitor
(fl_sim.safety_monitor, ``safety_*`` parameters) watches every step: a joint at its stop, beyond
its velocity limit, or a torque saturated for too long is a safety stop. The plant then brakes
the arm, holds it at rest, applies no command until ``~/reset_safety`` (std_srvs/Trigger) is
called, logs the reason and publishes it in PlantStatus (``safety_stop``, ``safety_reason``) at
once; ``fl_graph`` ends the run on it, non-zero. Time goes on meanwhile (lockstep: a step per
answered state, as before).
"""

import gc
import sys
import time
from typing import Callable, Dict, Optional, Tuple

import numpy as np
from fl_msgs.msg import AppliedCommandBatch, GroundTruthBatch, PlantStatus, TorqueCommand
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String
from std_srvs.srv import Trigger

from fl_learning import qos, topics
from fl_learning.conversions import time_msg
from fl_learning.event_loop import EventLoop
from fl_learning.node_runtime import ConfigurationError, Watchdog, run_node
from fl_learning.parameters import declare
from fl_learning.rejections import RejectionCounter
from fl_learning.robot_model import RobotModel
from fl_learning.intra_process import create_publisher, create_subscription
from fl_learning.transitions import Applied
from fl_learning.validation import InvalidInput
from fl_learning.input_bounds import InputBounds
from fl_learning.wire import TorqueReading, Wire
from fl_sim.description import iiwa7_urdf
from fl_sim.encoder import EncoderNoise, PositionEncoder
from fl_sim.payload import FLANGE_COM, Payload
from fl_sim.plant import RK4_SUBSTEPS, Plant, PlantConfig, StepResult
from fl_sim.safe_hold import hold_torque
from fl_sim.safety_monitor import SafetyMonitor, SafetySettings
from fl_sim.wall_schedule import WallSchedule
from rclpy.node import Node


HOLD_LOG_PERIOD = 1.0  # s (wall): the most often the realtime plant logs about the safe hold
#: s: the longest the realtime loop's thread waits for the GIL behind another thread of its
#: process that holds it (the bag writer's chunk closer; Python's default, 5 ms, is five periods:
#: measured here as steps that woke up to 5 ms late).
GIL_SWITCH_INTERVAL = 1e-4


class PlantNode(Node):

    def __init__(self) -> None:
        super().__init__('plant')
        self.mode = declare(self, 'mode', 'lockstep', 'lockstep: step when the command answering '
                            'the last state arrives; realtime: one step per wall period',
                            choices=('lockstep', 'realtime'))
        rate = declare(self, 'rate', 1000.0, 'steps per second of sim time [Hz]', (10.0, 10000.0))
        urdf = declare(self, 'robot_description', '', 'nominal URDF (empty: the shipped iiwa 7)')
        self.duration = declare(self, 'duration', 0.0, 'sim seconds to run, then stop stepping '
                                '(0: until shut down)', (0.0, 1e6))
        self.command_timeout = declare(self, 'command_timeout', 30.0, 'lockstep: wall seconds to '
                                       'wait for a command before failing; realtime: seconds '
                                       'without commands before the safe hold', (0.001, 3600.0))
        self.command_deadline = declare(self, 'command_deadline', 0.5, 'realtime: fraction of the '
                                        'period to wait for the command answering the state',
                                        (0.0, 0.9))
        self.catch_up_speed = declare(self, 'catch_up_speed', 1.1, 'realtime: how much faster '
                                      'than the wall clock the steps run while making up an '
                                      'overrun', (1.0, 1000.0))
        self.max_command_age_ns = round(1e9 * declare(
            self, 'max_command_age', 0.01, 'realtime: the oldest state a command may answer and '
            'still be applied [s]; older ones give the safe hold', (0.0, 3600.0)))
        self.hold_braking_time = declare(self, 'hold_braking_time', 0.05, 'braking time t_b of '
                                         'the safe hold command, q̈ ≈ −q̇ / t_b [s] (at least '
                                         'a period)', (1e-4, 10.0))
        self.autostart = declare(self, 'autostart', True, 'start stepping once a torque-command '
                                 'publisher and a state subscriber are matched (else wait for ~/start)')
        self.status_period = declare(self, 'status_period', 0.1, 'PlantStatus period [sim s]',
                                     (0.001, 10.0))
        clock_period = declare(self, 'clock_period', 0.01, '/clock period [sim s] (node clocks '
                               'need no more; the loop runs on message stamps)', (0.0, 1.0))
        batch_period = declare(self, 'batch_period', 0.01, 'sim seconds of steps per '
                               f'{topics.APPLIED_COMMAND} and {topics.GROUND_TRUTH} message',
                               (0.0, 1.0))
        throttle_period = declare(self, 'throttle_period', 0.005, 'sim seconds between the states '
                                  f'on {topics.JOINT_STATES_THROTTLE} (0: none)', (0.0, 10.0))
        config = self._plant_config(1.0 / rate)
        self.nominal_urdf = urdf or iiwa7_urdf()
        try:
            self.nominal = RobotModel.from_urdf_string(self.nominal_urdf)
            self.plant = Plant(self.nominal, config)
        except ValueError as error:
            raise ConfigurationError(str(error)) from error
        self.period_ns = round(1e9 / rate)
        if self.hold_braking_time < 2.0 / rate:   # fl_sim.safe_hold: T / t_b < 2 at the least
            raise ConfigurationError(f'hold_braking_time {self.hold_braking_time:g} s is shorter '
                                     f'than two periods of {rate:g} Hz: the hold would be unstable')
        self.clock_period_ns = max(self.period_ns, round(clock_period * 1e9))
        self.batch_period_ns = max(self.period_ns, round(batch_period * 1e9))
        self.throttle_period_ns = round(throttle_period * 1e9)
        if self.throttle_period_ns and self.throttle_period_ns % self.period_ns:
            raise ConfigurationError(f'throttle_period {throttle_period:g} s is not a whole number '
                                     f'of periods of {rate:g} Hz')
        self.names = list(self.nominal.joint_names)
        self.wire = Wire(self.names, bounds=InputBounds.from_limits(self.nominal.limits))
        self.monitor = self._safety_monitor(1.0 / rate)

        self.state_pub = create_publisher(self, JointState, topics.JOINT_STATES, qos.LOOP)
        self.throttle_pub = create_publisher(self, JointState, topics.JOINT_STATES_THROTTLE, qos.LOOP)
        self.applied_pub = create_publisher(self, AppliedCommandBatch, topics.APPLIED_COMMAND,
                                                 qos.LOOP)
        self.truth_pub = create_publisher(self, GroundTruthBatch, topics.GROUND_TRUTH, qos.LOOP)
        self.clock_pub = create_publisher(self, Clock, topics.CLOCK, qos.LOOP)
        self.status_pub = create_publisher(self, PlantStatus, topics.PLANT_STATUS, qos.STATUS)
        create_publisher(self, String, topics.ROBOT_DESCRIPTION, qos.LATCHED).publish(
            String(data=self.nominal_urdf))
        create_subscription(self, TorqueCommand, topics.TORQUE_COMMAND, self._on_command,
                            qos.newest_only(qos.LOOP) if self.mode == 'realtime' else qos.LOOP,
                            control_path=self.mode == 'realtime')
        self.create_service(Trigger, '~/start', self._on_start)
        self.create_service(Trigger, '~/reset_safety', self._on_reset_safety)
        self.watchdog = Watchdog(self.command_timeout)

        self.rejections = RejectionCounter(self.get_logger().warning)
        self.commands: Dict[int, TorqueReading] = {}   # by stamp [ns] (lockstep: answers to t_k)
        self.latest: Optional[TorqueReading] = None   # realtime: the newest valid command
        self.latest_wall = 0.0
        self.effort = np.zeros(self.nominal.n)   # applied over the step before the current one
        self.state, self.state_stamp = b'', 0   # the last /joint_states sent, its stamp [ns]
        self.hold_logged = -HOLD_LOG_PERIOD   # wall time of the last hold warning
        self.hold_said = False                # the last hold/resume line said holding
        self.started = False      # ~/start called (or autostart condition met)
        self.stepping = False     # x_0 published, the loop is running
        self.status = PlantStatus(mode=self.mode)
        self.status_wall = time.monotonic()
        self.status_steps = 0
        # by stamp [ns]: the measured states not in a batch yet
        self.measured: Dict[int, Tuple[np.ndarray, np.ndarray]] = {}
        self.applied: list = []   # the steps since the last batch, each waiting for its end state
        self.truth: list = []     # the ground truth of those steps
        self.get_logger().info(
            f'plant ready: {self.nominal.n} joints, {self.mode}, {rate:g} Hz, integrator '
            f'{config.integrator} (≥{config.substeps} sub-steps), deviation {config.deviation:g}, '
            f'seed {config.seed}, friction {"on" if config.friction_enabled else "off"}, payload '
            f'{"none" if config.payload is None else f"{config.payload.mass:g} kg at {config.payload.attach_time:g} s"}, '
            f'encoder noise {config.encoder_noise}, position-only {config.position_encoder}')

    def _safety_monitor(self, period: float) -> Optional[SafetyMonitor]:
        enabled = declare(self, 'safety_monitor', True, 'brake the arm on a joint at its '
                          'position limit, beyond its velocity limit, or a lasting saturation')
        factor = declare(self, 'safety_velocity_factor', 1.0, 'safety stop above this multiple '
                         "of a joint's velocity limit", (0.1, 10.0))
        saturation = declare(self, 'safety_saturation_time', 0.5, 'safety stop after this long '
                             'of saturated torque without a break [sim s]', (0.001, 60.0))
        if not enabled:
            return None
        return SafetyMonitor(self.nominal.limits, self.names, period,
                             SafetySettings(factor, saturation))

    def _plant_config(self, period: float) -> PlantConfig:
        integrator = declare(self, 'integrator', 'rk4', 'rk4 (realistic) or zoh_exact (ideal: '
                             'acceleration held over the step)', choices=('rk4', 'zoh_exact'))
        substeps = declare(self, 'substeps', RK4_SUBSTEPS, 'RK4 sub-steps per period', (1, 1000))
        seed = declare(self, 'seed', 0, 'seed of the model perturbation and encoder noise', (0, 2**31 - 1))
        deviation = declare(self, 'deviation', 0.2, 'relative deviation of every true inertial '
                            'parameter from the nominal one', (0.0, 0.9))
        friction = declare(self, 'friction', True, 'simulate joint friction (viscous + Coulomb + Stribeck)')
        payload_mass = declare(self, 'payload_mass', 0.0, 'payload at the flange [kg] (0: none)',
                               (0.0, 50.0))
        payload_com = declare(self, 'payload_com', list(FLANGE_COM), 'payload centre of mass in '
                              'the flange frame [m]', (-1.0, 1.0))
        payload_time = declare(self, 'payload_attach_time', 0.0, 'sim time the payload is '
                               'attached [s]', (0.0, 1e6))
        noise_q = declare(self, 'encoder_noise_position', 0.0, 'σ of measured q [rad]', (0.0, 1.0))
        noise_qd = declare(self, 'encoder_noise_velocity', 0.0, 'σ of measured q̇ [rad/s]', (0.0, 10.0))
        resolution = declare(self, 'encoder_resolution', 0.0, 'position-only measurement: the '
                             'encoder resolution [rad per count], q̇ estimated from the '
                             'positions (0: q̇ measured)', (0.0, 0.1))
        velocity_filter = declare(self, 'velocity_filter', 0.0, 'position-only measurement: the '
                                  "driver's velocity filter time constant [s] (0: none)",
                                  (0.0, 1.0))
        initial_q = declare(self, 'initial_position', [], 'q(0) [rad] (empty: plant default)',
                            array_type=float)
        initial_qd = declare(self, 'initial_velocity', [], 'q̇(0) [rad/s] (empty: zeros)',
                             array_type=float)
        if len(payload_com) != 3:
            raise ConfigurationError(f'payload_com needs 3 values, got {payload_com}')
        try:
            return PlantConfig(
                period=period, integrator=integrator, substeps=substeps, seed=seed,
                deviation=deviation, friction_enabled=friction,
                payload=(Payload(payload_mass, np.array(payload_com), payload_time)
                         if payload_mass > 0.0 else None),
                position_encoder=(PositionEncoder(resolution, velocity_filter) if resolution > 0.0
                                  else None),
                encoder_noise=(EncoderNoise(noise_q, noise_qd) if noise_q > 0.0 or noise_qd > 0.0
                               else None),
                initial_q=np.array(initial_q) if initial_q else None,
                initial_qd=np.array(initial_qd) if initial_qd else None)
        except ValueError as error:
            raise ConfigurationError(str(error)) from error

    # -- input ------------------------------------------------------------------------------

    def _on_command(self, data: bytes) -> None:
        try:
            command = self.wire.read_torque(data)
        except InvalidInput as error:
            self.rejections.reject(topics.TORQUE_COMMAND, error.kind, str(error))
            self.status.commands_rejected += 1
            return
        self.status.commands_received += 1
        if self.mode == 'lockstep':
            self.commands[command.stamp] = command
            self._step_lockstep()
        elif self.latest is None or command.stamp > self.latest.stamp:
            self.latest = command
            self.latest_wall = time.monotonic()

    def _on_reset_safety(self, request, response):
        response.success = self.plant.braked
        if not self.plant.braked:
            response.message = 'no safety stop to reset'
            return response
        response.message = f'brakes released after: {self.status.safety_reason}'
        self.get_logger().warning(response.message)
        self.monitor.reset()
        self.plant.release()
        self.status.safety_stop, self.status.safety_reason = False, ''
        return response

    def _on_start(self, request, response):
        response.success = not self.started
        response.message = 'started' if not self.started else 'already running'
        self.started = True
        if self.mode == 'lockstep':
            self._begin()
        return response

    # -- loop -------------------------------------------------------------------------------

    def _ready(self) -> bool:
        """Start condition: ~/start called, or (autostart) a command publisher and a state
        subscriber are on the graph; transient-local history covers the rest of discovery."""
        if self.autostart and not self.started:
            self.started = (self.count_publishers(topics.TORQUE_COMMAND) > 0
                            and self.state_pub.get_subscription_count() > 0)
        return self.started

    def _begin(self) -> None:
        """Publish x_0: the loop runs from here (lockstep: on each answering command)."""
        if self.stepping:
            return
        self.stepping = True
        self.get_logger().info(f'stepping ({self.mode})')
        self.wall_start = time.monotonic()
        self._publish_state()
        self.watchdog.waiting(self._missing_command)

    def check(self) -> None:
        """Between callbacks: the start condition, and a controller that stopped answering."""
        if self.mode == 'lockstep' and not self.stepping and self._ready():
            self._begin()
        self.watchdog.check()

    def _missing_command(self) -> str:
        stamp = self.plant.k * self.period_ns
        publishers = [i.node_name for i in self.get_publishers_info_by_topic(topics.TORQUE_COMMAND)]
        return (f'no TorqueCommand answering t = {stamp * 1e-9:.3f} s on {topics.TORQUE_COMMAND} '
                f'(publishers: {publishers or "none"}): the controller stopped answering')

    def _done(self) -> bool:
        """The last step is taken: t_k reached ``duration``."""
        return self._last(self.plant.k * self.period_ns)

    def _last(self, stamp: int) -> bool:
        """The state at ``stamp`` [ns] is the run's last."""
        return self.duration > 0.0 and stamp >= round(self.duration * 1e9)

    def _step_lockstep(self) -> None:
        """Step while the command answering the current state is there (usually once); the
        answer to the last state finishes the run."""
        while self.stepping and not self.status.finished:
            stamp = self.plant.k * self.period_ns
            command = self.commands.pop(stamp, None)
            if command is None:
                return
            # Commands answering other states (a duplicate, a stray publisher) are never applied.
            self.commands = {s: c for s, c in self.commands.items() if s > stamp}
            self.watchdog.satisfied()
            if self._done():
                self._finish()
                return
            self._step(command.effort, command)
            self.watchdog.waiting(self._missing_command)

    def own_schedule(self):
        """Realtime keeps a wall-clock schedule, inside which the process's other nodes are
        served (fl_learning.node_runtime); lockstep is reactive."""
        return self._run_realtime if self.mode == 'realtime' else None

    def _run_realtime(self, loop: EventLoop, between: Callable[[], None]) -> int:
        while loop.ok() and not self._ready():
            loop.spin_for(0.05)
            between()
        if not loop.ok():
            return 0
        self.stepping = True
        # A primed start: the clock starts once x_0 is answered (the controller answers with a
        # plan only, so the MPC has planned from x_0), not with a loop still starting up.
        self._publish_state()
        if not loop.spin_until(lambda: self.latest is not None, self.command_timeout):
            if loop.ok():
                self.get_logger().error(f'{self._missing_command()} within '
                                        f'{self.command_timeout:g} s of the start')
                return 1
            return 0
        self.get_logger().info('stepping (realtime)')
        sys.setswitchinterval(GIL_SWITCH_INTERVAL)
        gc.disable()   # while stepping: one collection stopped the loop for 9.6 ms here
        self.wall_start = started = time.monotonic()   # started: this step's start
        period = self.period_ns * 1e-9
        schedule = WallSchedule(started, period, self.catch_up_speed)
        published = True   # x_0
        while loop.ok() and not self._done():
            stamp = self.plant.k * self.period_ns
            if not published:
                self._publish_state(beside=False)
            published = False
            deadline = started + self.command_deadline * period
            loop.spin_until(lambda: self.latest is not None and self.latest.stamp >= stamp,
                            deadline - time.monotonic())
            why = None if self.plant.braked else self._hold_reason(stamp)   # braked: no torque
            command = None
            if self.plant.braked:
                tau = np.zeros(self.nominal.n)
            elif why is not None:
                tau = hold_torque(self.nominal, *self.plant.measure(), self.hold_braking_time)
                self.status.steps_held += 1
            else:
                command, tau = self.latest, self.latest.effort
                self.status.commands_late += command.stamp != stamp
            self._log_hold(why)
            self.status.holding = why is not None
            self._step(tau, command)
            self._publish_beside()   # of x_k, now that its step is applied
            start = schedule.next_start(time.monotonic())
            self.status.deadline_misses += schedule.late   # the next step starts late
            between()
            # until the next step: the work beside the control path and the other processes'
            # messages; after an overrun still one of each (fl_learning.event_loop)
            loop.spin_until(lambda: time.monotonic() >= start, start - time.monotonic())
            started = time.monotonic()
        gc.enable()
        self.get_logger().info(f'garbage collector back on: {gc.collect()} unreachable objects '
                               'made while stepping collected')
        if loop.ok():
            self._publish_state()
            self._finish()
            loop.spin_until(lambda: False, None)  # stay up until shut down
        return 0

    def _log_hold(self, why: Optional[str]) -> None:
        """Warn about the hold at most every ``HOLD_LOG_PERIOD`` while it lasts (it can start
        and end every step), and say once when the steps after a warning run on commands again.
        Not rclpy's ``throttle_duration_sec``: one call of it cost ~750 µs here."""
        now = time.monotonic()
        if why is not None and now - self.hold_logged >= HOLD_LOG_PERIOD:
            self.hold_logged, self.hold_said = now, True
            self.get_logger().warning(f'{why}: applying the safe hold command (nominal gravity, '
                                      f'braking); {self.status.steps_held} steps held so far')
        elif why is None and self.hold_said:
            self.hold_said = False
            self.get_logger().info(f'torque commands resumed ({self.status.steps_held} steps '
                                   'held so far)')

    def _hold_reason(self, stamp: int) -> Optional[str]:
        """Why the step at ``stamp`` [ns] must run on the safe hold command (None: it need not)."""
        if self.latest is None:
            return 'no torque command yet'
        if time.monotonic() - self.latest_wall > self.command_timeout:
            return f'no torque command for {self.command_timeout:g} s'
        age = stamp - self.latest.stamp
        if age > self.max_command_age_ns:
            return (f'the newest torque command answers a state {age * 1e-6:.1f} ms old (more '
                    f'than max_command_age, {self.max_command_age_ns * 1e-6:g} ms)')
        return None

    def _step(self, tau: np.ndarray, command: Optional[TorqueReading]) -> None:
        """Apply ``tau`` over the current step; lockstep publishes the next state at once,
        realtime at its tick."""
        braked = self.plant.braked
        result = self.plant.step(tau)
        self.status.steps_braked += braked
        if self.monitor is not None and not braked:
            reason = self.monitor.check(result.t + self.period_ns * 1e-9, self.plant.q,
                                        self.plant.qd, result.at_stop, result.saturated)
            if reason is not None:
                self._safety_stop(reason)
        if result.saturated.any():
            self.status.steps_saturated += 1
            if self.status.steps_saturated == 1 or self.status.steps_saturated % 1000 == 0:
                joints = [self.names[j] for j in np.flatnonzero(result.saturated)]
                self.get_logger().warning(f'torque saturated at t = {result.t:.3f} s on {joints} '
                                          f'({self.status.steps_saturated} steps so far)')
        self.status.steps += 1
        self.effort = result.tau_applied
        self._publish_step(result, command)
        if self.mode == 'lockstep':
            self._publish_state()
        if self.plant.k * self.period_ns % round(self.status_period * 1e9) == 0 and not self._done():
            self._publish_status()   # the last one comes from _finish

    def _safety_stop(self, reason: str) -> None:
        """Brake the arm and say why, at once (module docstring)."""
        self.plant.brake()
        self.status.safety_stop, self.status.safety_reason = True, reason
        self.get_logger().error(f'{reason}: the arm is braked and held; torque commands are not '
                                'applied until ~/reset_safety')
        self._publish_status()

    # -- output -----------------------------------------------------------------------------

    def _publish_state(self, beside: bool = True) -> None:
        """x_k on /joint_states (its effort: the torque applied over the step before, zero at
        k = 0), and with ``beside`` what is due beside it (:meth:`_publish_beside`)."""
        self.state_stamp = self.plant.k * self.period_ns
        q, qd = self.measured[self.state_stamp] = self.plant.measure()
        self.state = self.wire.encode_state(self.state_stamp, q, qd, self.effort)
        self.state_pub.publish(self.state)
        if beside:
            self._publish_beside()

    def _publish_beside(self) -> None:
        """Where due after the last state: the throttled state, the batch of the steps before
        and /clock; messages for other processes, which realtime sends once the step is applied
        (each costs the loop a delivery by the middleware: measured, the steps that sent them
        took 0.8 ms more)."""
        stamp = self.state_stamp
        if self.throttle_period_ns and (stamp % self.throttle_period_ns == 0 or self._last(stamp)):
            self.throttle_pub.publish(self.state)   # and the last: the reference's last demands
        if stamp % self.batch_period_ns == 0:
            self._publish_batch(stamp - self.period_ns)
        if stamp % self.clock_period_ns == 0:
            self.clock_pub.publish(Clock(clock=time_msg(stamp)))

    def _publish_step(self, result: StepResult, command: Optional[TorqueReading]) -> None:
        """Keep what step k applied and its ground truth for the next batch (``command`` None:
        the hold command, or none on a braked arm)."""
        stamp = result.k * self.period_ns
        self.applied.append((stamp, command, bool(result.saturated.any()), result.tau_applied))
        self.truth.append({
            'header.stamp': stamp, 'qdd_mean': result.qdd_mean, 'qdd_start': result.qdd_start,
            'mismatch_torque': result.mismatch_torque, 'position': result.position,
            'velocity': result.velocity, 'effort': result.tau_applied,
            'friction_torque': result.friction_torque, 'payload_attached': result.payload_attached})

    def _publish_batch(self, stamp: int) -> None:
        """The ground truth of the steps since the last batch and what the drive did over those
        whose end state is measured, the newest at ``stamp``; after the state that ends them, so
        each transition is whole (a step still waiting for its end goes with the next batch)."""
        ended = [step for step in self.applied if step[0] + self.period_ns in self.measured]
        if ended:
            zeros = np.zeros(self.nominal.n)
            steps = []
            for step_stamp, command, saturated, effort in ended:
                (q, qd), (q_next, qd_next) = (self.measured.pop(step_stamp),
                                              self.measured[step_stamp + self.period_ns])
                steps.append(Applied(
                    step_stamp, None if command is None else command.stamp, saturated, q, qd,
                    q_next, qd_next, zeros if command is None else command.qdd_desired,
                    zeros if command is None else command.compensation, effort))
            self.applied_pub.publish(self.wire.encode_applied(stamp, steps))
            self.applied = self.applied[len(ended):]
        if self.truth:
            self.truth_pub.publish(self.wire.encode_ground_truth(stamp, self.truth))
            self.truth = []

    def _publish_status(self) -> None:
        now = time.monotonic()
        steps = self.status.steps - self.status_steps
        if now > self.status_wall:
            self.status.real_time_factor = steps * self.period_ns * 1e-9 / (now - self.status_wall)
        self.status_wall, self.status_steps = now, self.status.steps
        self.status.header = Header(stamp=time_msg(self.plant.k * self.period_ns))
        self.status_pub.publish(self.status)

    def _finish(self) -> None:
        self._publish_batch((self.plant.k - 1) * self.period_ns)
        self.status.finished = True
        self._publish_status()
        wall = time.monotonic() - self.wall_start
        sim = self.plant.k * self.period_ns * 1e-9
        self.get_logger().info(
            f'finished: {self.plant.k} steps, {sim:.3f} s sim in {wall:.3f} s wall '
            f'(real-time factor {sim / wall:.3f}); commands rejected {self.status.commands_rejected}, '
            f'late {self.status.commands_late}, held {self.status.steps_held}, saturated steps '
            f'{self.status.steps_saturated}, deadline misses {self.status.deadline_misses}')


def main(args=None) -> None:
    sys.exit(run_node(PlantNode, args))
