"""Bring up the whole graph as separate processes, run it, stop it cleanly (``scripts/fl_graph``).

Order: a recorder process of its own first, then controller, dataset, learner, mpc and
reference, the plant's process last, with ``autostart`` off (see ``LAYOUTS`` for which nodes
share a process). Once every
topic of the loop has its publisher and subscribers on the graph, and the recorder subscribes to
every published topic, the plant's ``~/start`` service starts stepping.
Progress (sim time, real-time factor, samples, active-set size) comes from the status topics.
When the plant reports ``finished`` every process gets SIGINT, the recorder's last, so the bag is
complete. A node that exits early or non-zero stops the run: the others are stopped, the
recorder finishes its file, and the result names the node and shows the end of its log.

One graph per ROS domain: the loop's topics of two graphs on one domain mix, and each corrupts
the other's run. Before starting anything the probe looks for the loop's publishers (the plant on
``/joint_states``, the controller on ``/fl/torque_command``, …) for ``DISCOVERY_WAIT`` s and
refuses to start if it finds one. Discovery can take longer on a loaded machine, so from
start-up to the end of the run a graph also fails as soon as any of them is there twice
(``Graph.intruders``): then both runs stop. The message names the domain and the publishers.

SIGINT and SIGTERM (Ctrl-C, a supervisor's ``timeout``) stop a run the same way, the recorder
last, and the result says so (``fl_learning.stop_request.counting``; rclpy's own handlers are
off, they would only shut down a context).
"""

import argparse
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence, Set, Tuple

import rclpy
import yaml
from fl_msgs.msg import LearnerStatus, PlantStatus
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_system_default
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import Trigger

from fl_learning import qos, stop_request, topics
from fl_learning.conversions import stamp_ns
from fl_learning.node_runtime import LOOP_CPUS, LOOP_PRIORITY
from fl_mpc.reference import SinusoidalReference
from fl_sim import discovery
from fl_sim.composition import task_start
from fl_sim.processes import NodeProcess, realtime_permitted, ros_arguments

NODES = ('plant', 'controller', 'dataset', 'reference', 'recorder', 'learner', 'mpc')
EXECUTABLES = {'recorder': ('fl_sim', 'recorder'), 'controller': ('fl_learning', 'controller'),
               'dataset': ('fl_learning', 'dataset'), 'learner': ('fl_learning', 'learner'),
               'mpc': ('fl_mpc', 'mpc'), 'reference': ('fl_mpc', 'reference'),
               'plant': ('fl_sim', 'plant')}

# How the nodes are spread over processes (the recorder only when recording, the learner only
# with a GP); within a process, in this order (the plant first: it latches the URDF the others
# wait for).
# loop (the default): the 1 kHz loop (plant, controller, reference) and the recorder in one
#   process, where each step's messages are delivered in-process and recorded inside their
#   publishers (bench graph: a publish with a reader in another process costs several times one
#   without), and beside it learning (the dataset and the learner, taking the plant's batches)
#   and the 200 Hz MPC (taking throttled states), each in a process of its own: learning never
#   waits in the control path, and a long update never delays a plan;
# driver: the same with the plant alone, as a robot's driver runs: state and torque cross
#   processes every step;
# separate: one process per node, as with `ros2 run`; single: all in one.
LOOP = ('plant', 'controller', 'reference', 'recorder')
LEARNING = ('dataset', 'learner')


#: SCHED_FIFO priorities in realtime (where the system permits): the MPC's short plans must not
#: wait behind the learner's updates on their CPU, and the loop keeps its wall-clock schedule
#: ahead of everything. The realtime loop process's other threads (the middleware's) sit between
#: the two: a plan or a model version from another process is taken at once on either CPU, ahead
#: of the learner and the fits, without preempting the loop's thread (at the default policy they
#: waited up to a scheduler slice behind the learner on its CPU: plans used up to 10 ms late, the
#: arm swinging). Lockstep has no deadline to keep and takes no real-time priority: a SCHED_FIFO
#: process that does not block holds its CPU against everything at its priority and below (CI
#: here: two lockstep graphs of two test workers, their MPCs at FIFO 20 on one CPU; one MPC's
#: start-up never ran for 60 s, the learners beside them starved).
MPC_PRIORITY = 20
LOOP_MIDDLEWARE_PRIORITY = 25
REALTIME_LOOP_PRIORITY = 30


def process_priority(group: Sequence[str], mode: str) -> Optional[int]:
    """The real-time priority of a process of ``group``'s nodes (None: the default policy)."""
    if mode != 'realtime':
        return None
    if 'plant' in group:
        return REALTIME_LOOP_PRIORITY
    if 'mpc' in group and not set(group) & set(LOOP):
        return MPC_PRIORITY
    return None


#: The learner's niceness: the MPC's plans (in lockstep at the same niceness 0 as the learner,
#: in realtime above it) take its CPU at once, and in realtime its updates yield to the
#: hyperparameter fits it starts (fl_learning.fit_worker, nice 0 there), which at equal shares
#: took 2-12 s of a 20 s run on this machine, the learner learning at its initial
#: hyperparameters until then; a fit's model replaces the one the updates built meanwhile (and
#: catches up on the samples they lag behind).
LEARNER_NICENESS = 5


def process_niceness(group: Sequence[str], mode: str) -> Optional[int]:
    """The niceness of a process of ``group``'s nodes at the default policy (None: 0): the
    learner's, in lockstep always and in realtime where the loop and the MPC run above it
    (realtime_permitted)."""
    if 'learner' in group and (mode != 'realtime' or realtime_permitted()):
        return LEARNER_NICENESS
    return None


def process_cpus(group: Sequence[str], cpu_count: int) -> Optional[Set[int]]:
    """The CPUs a process of ``group``'s nodes is pinned to (GraphOptions.pin): the loop's nodes
    share the first, learning (dataset, learner) and the MPC the others; None on one CPU.

    Why: a message that wakes a process lets the kernel run that process on the waking one's
    CPU, and the loop's process then waits for a solve or an update to finish. Measured here
    (``bench graph``), a publish to the MPC's process cost ~1.1 ms unpinned and ~80 µs pinned.
    The hyperparameter fits' worker runs on every CPU at the lowest priority, in realtime at
    niceness 0, above the learner (LEARNER_NICENESS; fl_learning.fit_worker): it takes
    the time the two processes leave.
    """
    if cpu_count < 2:
        return None
    return (({0} if set(group) & set(LOOP) else set())
            | (set(range(1, cpu_count)) if set(group) & {*LEARNING, 'mpc'} else set()))
LAYOUTS = {
    'loop': (LOOP, LEARNING, ('mpc',)),
    'driver': (('plant',), LOOP[1:], LEARNING, ('mpc',)),
    'separate': tuple((name,) for name in NODES),
    'single': (NODES,),
}
DEFAULT_LAYOUT = 'loop'


# [s] to discover another graph's publishers before starting this one: a participant that misses
# the other's first announcements meets it at its next periodic one (fl_sim.discovery): two
# periods and a margin for the endpoints that follow (at most 0.67 s measured on 2 cores)
DISCOVERY_WAIT = 2.0 * discovery.ANNOUNCEMENT_PERIOD + 0.2

# topic -> (publisher nodes, subscriber nodes) the loop cannot start without; the learner's
# only when it runs.
WIRING = {
    topics.JOINT_STATES: (('plant',), ('controller',)),
    topics.JOINT_STATES_THROTTLE: (('plant',), ('mpc', 'reference')),
    topics.TORQUE_COMMAND: (('controller',), ('plant',)),
    topics.APPLIED_COMMAND: (('plant',), ('dataset',)),
    topics.ACCELERATION_COMMAND: (('mpc',), ('controller',)),
    topics.REFERENCE_PREVIEW: (('reference',), ('mpc',)),
}
LEARNER_WIRING = {
    topics.SAMPLES: (('dataset',), ('learner',)),
    topics.MISMATCH_MODEL: (('learner',), ('controller',)),
}


@dataclass
class GraphOptions:
    """What to run. ``parameters`` holds per-node ROS parameters (node name -> {name: value})."""

    duration: float = 10.0
    mode: str = 'lockstep'
    layout: str = DEFAULT_LAYOUT     # see LAYOUTS
    gp: str = 'sparse'               # sparse | exact | none (the learner's model; none: no learner)
    seed: int = 0
    record: Optional[Path] = None
    params_files: List[Path] = field(default_factory=list)
    parameters: Dict[str, Dict[str, object]] = field(default_factory=dict)
    run_dir: Path = Path('runs/graph')
    start_timeout: float = 60.0
    wall_timeout: Optional[float] = None   # default: 20 x duration + 120 s
    progress: bool = True
    pin: bool = True                 # pin the processes to CPUs, with priorities (process_cpus)
    # Look for another graph for DISCOVERY_WAIT s before starting. False: the caller has just
    # done so (the experiment's later scenarios); the check during the run stays.
    check_domain: bool = True


@dataclass
class GraphResult:
    exit_code: int
    message: str
    wall_time: float
    sim_time: float
    bag: Optional[Path]
    logs: Dict[str, Path]
    failed_node: Optional[str] = None   # its process label, or 'fl_graph' (domain not its own)
    cpu_seconds: Dict[str, float] = field(default_factory=dict)   # per node, during the run
    plant_status: Optional[PlantStatus] = None                    # the last one received

    @property
    def real_time_factor(self) -> float:
        return self.sim_time / self.wall_time if self.wall_time > 0 else 0.0

    @property
    def safety_stop(self) -> Optional[str]:
        """Why the plant's safety monitor braked the arm and ended the run (None: it did not)."""
        status = self.plant_status
        return status.safety_reason if status is not None and status.safety_stop else None


def node_parameters(options: GraphOptions) -> Dict[str, Dict[str, object]]:
    """Per-node parameters the options imply, before the user's files and overrides."""
    common = {'use_sim_time': True}
    mode = {'mode': options.mode}
    q0, qd0 = task_start(SinusoidalReference.paper_task())
    parameters = {
        'plant': {**common, **mode, 'seed': options.seed, 'duration': options.duration,
                  'autostart': False, 'initial_position': q0.tolist(),
                  'initial_velocity': qd0.tolist()},
        'controller': {**common, **mode, 'compensation': options.gp != 'none'},
        'dataset': {**common},
        'mpc': {**common, **mode},
        'reference': {**common},
    }
    if options.gp != 'none':
        parameters['learner'] = {**common, **mode, 'gp': options.gp}
        if options.pin:
            parameters['learner']['fit_cpus'] = list(range(os.cpu_count() or 1))
            if options.mode == 'realtime' and realtime_permitted():   # the loop and the MPC
                parameters['learner']['fit_niceness'] = 0                # above it (priorities)
    if options.record is not None:
        parameters['recorder'] = {'output': str(options.record), 'topics': list(topics.GRAPH_TOPICS)}
    for node, values in options.parameters.items():
        parameters.setdefault(node, {}).update(values)
    stride = parameters.get('learner', {}).get('learn_stride')
    if stride is not None:   # the dataset makes the samples the learner learns from
        parameters['dataset'].setdefault('learn_stride', stride)
    return parameters


def write_params_file(path: Path, parameters: Dict[str, Dict[str, object]]) -> Path:
    """The parameters as a ROS 2 parameter file (``node: {ros__parameters: {...}}``)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump({node: {'ros__parameters': values}
                                    for node, values in parameters.items()}, sort_keys=True))
    return path


class Graph:
    """The running processes and a probe node watching the ROS graph."""

    def __init__(self, options: GraphOptions, stopped: Callable[[], bool]) -> None:
        self.options = options
        self.stopped = stopped   # a stop was asked for (SIGINT/SIGTERM)
        self.run_dir = options.run_dir
        self.context = rclpy.Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('fl_graph', context=self.context)
        self.plant_status: Optional[PlantStatus] = None
        self.learner_status: Optional[LearnerStatus] = None
        self.start_client = self.node.create_client(Trigger, '/plant/start',
                                                    qos_profile=qos_profile_system_default)
        self.processes: Dict[str, NodeProcess] = {}
        self.wiring = {**WIRING, **(LEARNER_WIRING if options.gp != 'none' else {})}
        self.groups: List[Tuple[str, ...]] = []   # the nodes of each process started
        self.warned_priority = False
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def watch(self) -> None:
        """Follow the plant's and the learner's status (once the domain is known to be ours)."""
        self.node.create_subscription(PlantStatus, topics.PLANT_STATUS,
                                      lambda m: setattr(self, 'plant_status', m), qos.STATUS)
        self.node.create_subscription(LearnerStatus, topics.LEARNER_STATUS,
                                      lambda m: setattr(self, 'learner_status', m), qos.STATUS)

    def spin(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return
            self.executor.spin_once(timeout_sec=min(remaining, 0.05))

    def start(self, group: Sequence[str], params_file: Path) -> None:
        """Start one process holding the nodes of ``group`` (a container if more than one)."""
        env = dict(os.environ, PYTHONUNBUFFERED='1', RCUTILS_COLORIZED_OUTPUT='0')
        arguments = ros_arguments(params_files=[params_file, *self.options.params_files])
        if len(group) == 1:
            package, executable = EXECUTABLES[group[0]]
        else:
            package, executable = 'fl_sim', 'container'
            arguments = [*group, *arguments]
        label = '+'.join(group)
        self.groups.append(tuple(group))
        pin = self.options.pin
        cpus = process_cpus(group, os.cpu_count() or 1) if pin else None
        priority = process_priority(group, self.options.mode) if pin else None
        if cpus is not None and set(group) & set(LOOP):
            # the loop's thread alone; its middleware threads stay free to take messages from
            # the other processes while it computes (fl_learning.node_runtime.LOOP_CPUS)
            env[LOOP_CPUS] = ','.join(str(cpu) for cpu in sorted(cpus))
            if priority is not None:
                env[LOOP_PRIORITY] = str(priority)
                priority = LOOP_MIDDLEWARE_PRIORITY
            cpus = None
        niceness = process_niceness(group, self.options.mode) if pin else None
        process = NodeProcess(package, executable, self.run_dir / 'logs' / f'{label}.log',
                              arguments, env, cpus, priority, niceness).start()
        self.processes[label] = process
        if priority is not None and not process.realtime() and not self.warned_priority:
            self.warned_priority = True
            _say(self.options, f'{label}: real-time priority not permitted here; it runs at the '
                               'default priority (expect later plans and commands)')

    def dead(self) -> Optional[str]:
        """Label (its nodes, joined by '+') of a process that has exited, if any."""
        for label, process in self.processes.items():
            if not process.alive():
                return label
        return None

    def wired(self) -> List[str]:
        """Missing endpoints, as 'topic: publisher/subscriber node' lines (empty: all there). A
        subscriber in its publishers' process takes the topic from them directly
        (fl_learning.intra_process): it has no endpoint on the graph, and is there with them."""
        missing = []
        for topic, (publishers, subscribers) in self.wiring.items():
            offered = {i.node_name for i in self.node.get_publishers_info_by_topic(topic)}
            taken = {i.node_name for i in self.node.get_subscriptions_info_by_topic(topic)}
            missing += [f'{topic}: publisher {n}' for n in publishers if n not in offered]
            missing += [f'{topic}: subscriber {n}' for n in subscribers if n not in taken
                        and not any({n, *publishers} <= set(group) for group in self.groups)]
        if self.options.record is not None:  # the recorder takes every topic that has a publisher
            log = next(process.log() for label, process in self.processes.items()
                       if 'recorder' in label.split('+'))
            missing += [f'{topic}: recorder' for topic in topics.GRAPH_TOPICS
                        if self.node.get_publishers_info_by_topic(topic)
                        and f'recording {topic} [' not in log]
        return missing

    def holder(self, node: str) -> str:
        """The label of the process that holds ``node`` (its log tells why it is missing); the
        plant's if none does."""
        return next((label for label in self.processes if node in label.split('+')),
                    next(label for label in self.processes if 'plant' in label.split('+')))

    def intruders(self, ours: int) -> List[str]:
        """'topic: node ×n' for each loop publisher on the domain more than ``ours`` times (0
        before this graph's nodes start, 1 after): another graph's (empty: none)."""
        found = []
        for topic, (publishers, _) in self.wiring.items():
            names = [i.node_name for i in self.node.get_publishers_info_by_topic(topic)]
            found += [f'{topic}: {name} ×{names.count(name)}' for name in publishers
                      if names.count(name) > ours]
        return found

    def discover_intruders(self, seconds: float) -> List[str]:
        """:meth:`intruders` before this graph starts, as soon as discovery shows one, within
        ``seconds``."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline and not self.stopped():
            self.spin(0.1)
            found = self.intruders(ours=0)
            if found:
                return found
        return []

    def occupied(self, intruders: List[str]) -> str:
        return (f'another graph is on ROS_DOMAIN_ID {self.context.get_domain_id()} (publishers '
                f'{", ".join(intruders)}): give each run a domain of its own')

    def call_start(self, timeout: float) -> bool:
        if not self.start_client.wait_for_service(timeout_sec=timeout):
            return False
        future = self.start_client.call_async(Trigger.Request())
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        return future.done()

    def cpu_seconds(self) -> Dict[str, float]:
        return {name: process.cpu_seconds() for name, process in self.processes.items()}

    def stop(self, names: Sequence[str], timeout: float = 10.0) -> Dict[str, Optional[int]]:
        """SIGINT to the processes of ``names`` at once, then their exit codes (each waited for
        up to ``timeout``, see :meth:`NodeProcess.stop`)."""
        stopping = {name: self.processes[name] for name in names if name in self.processes}
        for process in stopping.values():
            process.send_signal()
        return {name: process.wait_stopped(timeout) for name, process in stopping.items()}

    @property
    def sim_time(self) -> float:
        """Sim time of the newest plant status [s]."""
        return 0.0 if self.plant_status is None else stamp_ns(self.plant_status.header.stamp) * 1e-9

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=0.0)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def run_graph(options: GraphOptions) -> GraphResult:
    """Run the graph as ``options`` say; never raises for a node failure (see the result).

    :raises ValueError: for an unknown layout.
    """
    if options.layout not in LAYOUTS:
        raise ValueError(f'layout must be one of {sorted(LAYOUTS)}, got {options.layout!r}')
    options.run_dir.mkdir(parents=True, exist_ok=True)
    params_file = write_params_file(options.run_dir / 'params.yaml', node_parameters(options))
    absent = {name for name, absent in (('recorder', options.record is None),
                                        ('learner', options.gp == 'none')) if absent}
    groups = [tuple(n for n in group if n not in absent) for group in LAYOUTS[options.layout]]
    groups = [group for group in groups if group]
    wall_timeout = options.wall_timeout or 20.0 * options.duration + 120.0
    discovery.use_project_profiles()
    with stop_request.counting() as stopped:
        return _run(options, Graph(options, stopped), params_file, groups, wall_timeout)


def _run(options: GraphOptions, graph: Graph, params_file: Path, groups: List[Tuple[str, ...]],
         wall_timeout: float) -> GraphResult:
    plant_group = next(g for g in groups if 'plant' in g)
    recorder_alone = ('recorder',) in groups
    started = time.monotonic()
    failure: Optional[str] = None
    message = ''
    wall, cpu = 0.0, {}
    try:
        intruders = graph.discover_intruders(DISCOVERY_WAIT) if options.check_domain else []
        if intruders:
            failure, message = 'fl_graph', graph.occupied(intruders)
        else:
            graph.watch()
        if failure is None and recorder_alone:   # first: subscribed before anything is published
            graph.start(('recorder',), params_file)
            if not graph.processes['recorder'].wait_for_log('writing', options.start_timeout):
                failure = 'recorder'
        if failure is None:
            for group in groups:
                if group is not plant_group and group != ('recorder',):
                    graph.start(group, params_file)
            graph.spin(0.2)
            graph.start(plant_group, params_file)
            failure, message = _wait_until_wired(graph, options.start_timeout)
        if failure is None:
            _say(options, f'graph up in {time.monotonic() - started:.1f} s; starting the plant')
            if not graph.call_start(options.start_timeout):
                failure, message = 'plant', 'the plant ~/start service did not answer'
        run_started = time.monotonic()
        cpu_start = graph.cpu_seconds()
        if failure is None:
            failure, message = _supervise(graph, options, wall_timeout)
        wall = time.monotonic() - run_started
        cpu = {name: used - cpu_start.get(name, 0.0) for name, used in graph.cpu_seconds().items()}
    finally:
        sim = graph.sim_time
        last = [label for label in graph.processes if 'recorder' in label.split('+')]
        codes = graph.stop([label for label in graph.processes if label not in last])
        graph.spin(0.2)
        codes.update(graph.stop(last, timeout=120.0))   # it drains what it has queued
        graph.close()
    logs = {name: process.log_path for name, process in graph.processes.items()}
    if failure is None:
        bad = {name: code for name, code in codes.items() if code not in (0, None)}
        if bad:
            failure = sorted(bad)[0]
            message = f'{failure} exited with status {bad[failure]} on shutdown'
    if failure is not None:
        process = graph.processes.get(failure)
        if process is not None:
            message = message or f'{failure} died (exit status {process.returncode})'
            message += f'\n--- last lines of {failure}.log ---\n{process.log()[-3000:]}'
        return GraphResult(1, message, wall, sim, options.record, logs, failure, cpu,
                           graph.plant_status)
    return GraphResult(0, f'finished {sim:.3f} s of sim time in {wall:.1f} s '
                          f'(real-time factor {sim / wall if wall else 0:.3f}); CPU per sim second: '
                          + ', '.join(f'{n} {c / sim:.2f} s' for n, c in cpu.items() if sim > 0),
                       wall, sim, options.record, logs, None, cpu, graph.plant_status)


def _trouble(graph: Graph, died: Callable[[str], str]) -> Optional[Tuple[str, str]]:
    """(who, why) for a stop asked for, a process that has exited (``died`` words it) or
    another graph on the domain; None while none of them."""
    if graph.stopped():
        return 'fl_graph', f'stopped by SIGINT/SIGTERM at sim t = {graph.sim_time:.3f} s'
    dead = graph.dead()
    if dead is not None:
        return dead, died(dead)
    intruders = graph.intruders(ours=1)
    return ('fl_graph', graph.occupied(intruders)) if intruders else None


def _wait_until_wired(graph: Graph, timeout: float):
    deadline = time.monotonic() + timeout
    missing: List[str] = ['(not checked yet)']
    while time.monotonic() < deadline:
        trouble = _trouble(graph, lambda dead: f'{dead} exited during start-up')
        if trouble is not None:
            return trouble
        missing = graph.wired()
        if not missing:
            graph.spin(0.3)   # let discovery finish matching what the graph already shows
            return None, ''
        graph.spin(0.1)
    return (graph.holder(missing[0].rsplit(' ', 1)[-1]),
            f'graph not wired after {timeout:g} s; missing: {", ".join(missing)}')


def _supervise(graph: Graph, options: GraphOptions, wall_timeout: float):
    started = last_report = time.monotonic()
    while True:
        graph.spin(0.1)
        trouble = _trouble(graph, lambda dead: f'{dead} died (exit status '
                                               f'{graph.processes[dead].returncode})')
        if trouble is not None:
            return trouble
        status = graph.plant_status
        if status is not None and status.safety_stop:   # the arm is braked: the run is over
            _report(graph, options, started)
            return graph.holder('plant'), status.safety_reason
        if status is not None and status.finished:
            _report(graph, options, started)
            return None, ''
        now = time.monotonic()
        if now - started > wall_timeout:
            return 'plant', f'no end after {wall_timeout:g} s wall (plant at step {status.steps if status else 0})'
        if now - last_report >= 2.0:
            last_report = now
            _report(graph, options, started)


def _report(graph: Graph, options: GraphOptions, started: float) -> None:
    status, learner = graph.plant_status, graph.learner_status
    if status is None:
        return
    sim = graph.sim_time
    line = (f'sim {sim:7.2f} / {options.duration:g} s  rtf {sim / max(time.monotonic() - started, 1e-9):5.2f}'
            f'  late {status.commands_late}  held {status.steps_held}  saturated {status.steps_saturated}')
    if learner is not None:
        line += (f'  samples {learner.samples_received}  active {learner.active_set_size}/'
                 f'{learner.active_set_capacity}  fits {learner.hyperparameter_fits}')
    _say(options, line)


def _say(options: GraphOptions, text: str) -> None:
    if options.progress:
        print(f'fl_graph: {text}', flush=True)


def parse_assignment(text: str):
    """``node.name=value`` (YAML value) -> (node, name, value)."""
    key, _, value = text.partition('=')
    node, _, name = key.partition('.')
    if not (node and name and _):
        raise argparse.ArgumentTypeError(f'expected node.parameter=value, got {text!r}')
    return node, name, yaml.safe_load(value)


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog='fl_graph', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--duration', type=float, default=10.0, help='sim seconds (default 10)')
    parser.add_argument('--mode', choices=('lockstep', 'realtime'), default='lockstep')
    parser.add_argument('--layout', choices=sorted(LAYOUTS), default=DEFAULT_LAYOUT,
                        help='nodes per process: loop (the 1 kHz loop and the recorder in one, '
                        'the learner and the MPC in another; default), driver (the same with the '
                        'plant alone), separate (one each), single (all in one)')
    parser.add_argument('--gp', choices=('on', 'off', 'sparse', 'exact'), default='on',
                        help='GP compensation: on (= sparse), exact (the paper\'s GP), off')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--params', type=Path, action='append', default=[],
                        help='ROS 2 parameter file (node: {ros__parameters: ...}); repeatable')
    parser.add_argument('--set', type=parse_assignment, action='append', default=[],
                        metavar='NODE.PARAM=VALUE', help='one parameter, e.g. plant.payload_mass=2')
    parser.add_argument('--record', type=Path, help='MCAP file to record every graph topic to')
    parser.add_argument('--run-dir', type=Path, help='where logs and the parameter file go '
                        '(default runs/graph-<time>)')
    parser.add_argument('--quiet', action='store_true', help='no progress lines')
    parser.add_argument('--no-pin', action='store_true', help='leave the processes to the '
                        "scheduler (default: the loop's on the first CPU, the learner's and the "
                        "MPC's on the others, the MPC and the realtime loop at real-time "
                        'priorities where permitted)')
    args = parser.parse_args(argv)
    parameters: Dict[str, Dict[str, object]] = {}
    for node, name, value in args.set:
        parameters.setdefault(node, {})[name] = value
    run_dir = args.run_dir or Path('runs') / f'graph-{time.strftime("%Y%m%d-%H%M%S")}'
    options = GraphOptions(duration=args.duration, mode=args.mode, layout=args.layout,
                           gp={'on': 'sparse', 'off': 'none'}.get(args.gp, args.gp), seed=args.seed,
                           record=args.record, params_files=args.params, parameters=parameters,
                           run_dir=run_dir, progress=not args.quiet, pin=not args.no_pin)
    result = run_graph(options)
    print(f'fl_graph: {result.message}' if result.exit_code == 0
          else f'fl_graph: FAILED: {result.message}', file=sys.stdout if result.exit_code == 0 else sys.stderr)
    print(f'fl_graph: logs in {run_dir / "logs"}' + (f', bag {result.bag}' if result.bag else ''))
    return result.exit_code


if __name__ == '__main__':
    sys.exit(main())
