"""One recorded run, from its bag alone: numpy arrays on the plant's step grid (:func:`load_run`).

Every per-step quantity lives on the plant's step grid t_k = t_0 + k T (k = 0 … K−1, t_0 and T
from the /joint_states header stamps): a 1 kHz message with stamp t_k fills row k, a step without
one is NaN. The plant steps k = 0 … N−1 carry ground truth; /joint_states, /fl/reference and
/fl/torque_command also have the final state k = N. The topics that travel in batches
(:data:`BATCHES`: ground truth, applied commands, learning samples) are read element by element,
each element a message of its own on the grid.
"""

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from fl_learning.robot_model import RobotModel
from fl_learning.topics import (ACCELERATION_COMMAND, APPLIED_COMMAND, CONTROLLER_STATUS,
                                DATASET_STATUS, GROUND_TRUTH, JOINT_STATES, LEARNER_STATUS,
                                PLANT_STATUS, REFERENCE, ROBOT_DESCRIPTION, SAMPLES,
                                TORQUE_COMMAND)
from fl_sim.bag import (BagError, BagInfo, PathLike, TimedMessage, read_info,
                        read_topics)

REQUIRED_TOPICS = (JOINT_STATES, REFERENCE, TORQUE_COMMAND, GROUND_TRUTH, ROBOT_DESCRIPTION)
OPTIONAL_TOPICS = (SAMPLES, APPLIED_COMMAND, ACCELERATION_COMMAND, LEARNER_STATUS, PLANT_STATUS,
                   DATASET_STATUS, CONTROLLER_STATUS)
#: Batch topic -> the field holding its per-step elements (each a message with a header).
BATCHES = {GROUND_TRUTH: 'steps', APPLIED_COMMAND: 'steps', SAMPLES: 'samples'}
STEP_TOPICS = (JOINT_STATES, REFERENCE, TORQUE_COMMAND, GROUND_TRUTH, SAMPLES, APPLIED_COMMAND)


@dataclass(frozen=True)
class StepCoverage:
    """How a 1 kHz topic covers the step grid: ``count`` messages on steps first … last, every
    ``stride``-th step (1; the samples: every step the learner learns from)."""

    count: int
    first_step: Optional[int]
    last_step: Optional[int]
    duplicates: int   # messages beyond the first on a step
    missing: int      # steps of the stride in [first_step, last_step] without a message
    stride: int = 1

    @property
    def one_per_step(self) -> bool:
        return self.count > 0 and self.duplicates == 0 and self.missing == 0


@dataclass(frozen=True)
class Run:
    """One recorded run. Per-step arrays have K rows (step k at ``t[k]``), NaN where the topic has
    no message on step k; n = number of joints, ordered as ``joint_names``."""

    path: Path
    joint_names: Tuple[str, ...]
    period: float                 # T [s]
    steps: int                    # N, plant steps with ground truth (k = 0 … N−1)
    t: np.ndarray                 # (K,) t_k [s, sim time]
    q_measured: np.ndarray        # (K, n) /joint_states position [rad]
    q_reference: np.ndarray       # (K, n) /fl/reference position q_d [rad]
    q_true: np.ndarray            # (K, n) ground-truth q_k [rad]
    qdd_mean: np.ndarray          # (K, n) (q̇_{k+1} − q̇_k) / T, true [rad/s²]
    qdd_start: np.ndarray         # (K, n) true q̈(t_k) [rad/s²]
    mismatch_torque: np.ndarray   # (K, n) (M − M̂) q̈ + (η − η̂) + τ_f, true [N m]
    payload_attached: np.ndarray  # (K,) bool, False where no ground truth
    qdd_desired: np.ndarray       # (K, n) q̈_d of the torque command [rad/s²]
    tau_command: np.ndarray       # (K, n) τ of the torque command answering x_k [N m]
    tau_applied: np.ndarray       # (K, n) τ the plant applied over step k (/joint_states of k+1) [N m]
    command_age: np.ndarray       # (K,) t_k − the stamp of the state the applied command answers [s];
                                  # NaN on a step without its report or on the safe hold command
    held: np.ndarray              # (K,) bool: the plant applied its safe hold command over step k
    compensation: np.ndarray      # (K, n) GP compensation f of the torque command [N m]
    qdd_gramian: np.ndarray       # (K, n) q̈_g of the usable samples, at their window's end [rad/s²]
    sample_window: int            # transitions per learning sample (the dataset's sample_window)
    unusable_samples: Mapping[str, int]  # reason -> count of samples marked unusable
    effort_limit: np.ndarray      # (n,) the nominal model's effort limits [N m]
    tip_frame: str
    tip_reference: np.ndarray     # (K, 3) FK(q_d) of the nominal model [m]
    tip_true: np.ndarray          # (K, 3) FK(q_true) of the nominal model [m]
    learner: Mapping[str, np.ndarray]  # /fl/learner_status series: 't' [s] and fields
    controller: Mapping[str, np.ndarray]  # /fl/controller_status series: 't' [s] and fields
    mpc: Mapping[str, np.ndarray]      # /fl/acceleration_command series: 't' [s] and fields
    plant: Mapping[str, np.ndarray]    # /fl_sim/plant_status series: 't' [s] and fields
    final_status: Mapping[str, Mapping[str, object]]  # topic -> fields of its last status message
    coverage: Mapping[str, StepCoverage]  # 1 kHz topic -> how it covers the step grid
    message_counts: Mapping[str, int]     # every topic of the bag
    recorder_drops: Optional[Mapping[str, int]]  # None: the recording did not finish
    finished: bool                # the bag file is complete (footer present)
    wall_span: float              # log-time span of /joint_states [s, wall clock]


_CONTROLLER_SERIES = ('predict_time_us', 'predict_time_us_p99', 'model_version')
_LEARNER_SERIES = ('samples_received', 'active_set_size', 'predict_time_us', 'update_time_us',
                   'predict_time_us_p99', 'update_time_us_p99')
_MPC_SERIES = ('solve_time_us', 'status', 'iterations')
_PLANT_SERIES = ('real_time_factor',)
_FINAL_FIELDS = {
    LEARNER_STATUS: ('model', 'learning_enabled', 'samples_received', 'samples_rejected',
                     'samples_absorbed', 'active_set_size', 'active_set_capacity',
                     'hyperparameter_fits', 'inputs_rejected', 'last_rejection', 'residual_rms',
                     'target_rms', 'model_version'),
    CONTROLLER_STATUS: ('mode', 'compensation_enabled', 'commands_published', 'model_version',
                        'model_versions_received', 'model_points', 'inputs_rejected',
                        'last_rejection'),
    PLANT_STATUS: ('mode', 'steps', 'commands_received', 'commands_rejected', 'commands_late',
                   'steps_held', 'steps_saturated', 'deadline_misses', 'real_time_factor',
                   'holding', 'finished'),
    DATASET_STATUS: ('transitions', 'samples_published', 'samples_unusable', 'inputs_rejected',
                     'drop_reasons', 'drop_counts'),
}


def _stamp_ns(message: object) -> int:
    return message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec


def _command_stamp_ns(message: object) -> int:
    return message.command_stamp.sec * 1_000_000_000 + message.command_stamp.nanosec


def _next_stamp_ns(message: object) -> int:
    return message.next_stamp.sec * 1_000_000_000 + message.next_stamp.nanosec


def _steps(rows: Sequence[TimedMessage], origin: int, period: int,
           stamp: Callable[[object], int] = _stamp_ns) -> np.ndarray:
    """k = round((stamp − t_0) / T) of every message (t_0, T [ns])."""
    stamps = np.array([stamp(message) for _, _, message in rows], dtype=np.int64)
    return np.rint((stamps - origin) / period).astype(np.int64)


@dataclass(frozen=True)
class _Grid:
    """The step grid t_k = t_0 + k T, k = 0 … size−1, and the joint order of the run."""

    origin: int   # t_0 [ns]
    period: int   # T [ns]
    size: int     # K
    joints: Tuple[str, ...]

    def place(self, values: np.ndarray, steps: np.ndarray) -> np.ndarray:
        """Rows of ``values`` (one per message) at their ``steps``: (K, …), NaN on steps without
        a message; of several messages on a step, the last counts."""
        grid = np.full((self.size,) + values.shape[1:], np.nan)
        keep = (steps >= 0) & (steps < self.size)
        grid[steps[keep]] = values[keep]
        return grid

    def joint_field(self, topic: str, rows: Sequence[TimedMessage], name: str) -> np.ndarray:
        """(messages, n) per-joint array field ``name``, columns in the run's joint order (the
        topic's joint order is its first message's ``name`` list)."""
        if not rows:
            return np.empty((0, len(self.joints)))
        try:
            values = np.asarray([getattr(message, name) for _, _, message in rows], dtype=float)
        except ValueError as error:
            raise BagError(f'{topic}: {name} is not one array per message of equal length '
                           f'({error})') from error
        names = list(rows[0][2].name)
        if values.ndim != 2 or values.shape[1] != len(names):
            raise BagError(f'{topic}: {name} has shape {values.shape[1:]}, the messages name '
                           f'{len(names)} joints')
        return values[:, _columns(topic, names, self.joints)]


def _origin_and_period(joint_states: Sequence[TimedMessage]) -> Tuple[int, int]:
    """(t_0, T) [ns]: the first /joint_states stamp and the median spacing of its stamps."""
    stamps = np.unique([_stamp_ns(message) for _, _, message in joint_states])
    if stamps.size < 2:
        raise BagError(f'{JOINT_STATES} has {stamps.size} distinct stamps; need at least 2')
    if not joint_states[0][2].name:
        raise BagError(f'{JOINT_STATES}: the first message names no joint')
    return int(stamps[0]), int(np.median(np.diff(stamps)))


def _columns(topic: str, names: Sequence[str], joints: Sequence[str]) -> np.ndarray:
    """Index in ``names`` of each joint of ``joints``."""
    missing = [joint for joint in joints if joint not in names]
    if missing:
        raise BagError(f'{topic}: no joint {", ".join(missing)} among {list(names)}')
    return np.array([list(names).index(joint) for joint in joints])


def _coverage(steps: np.ndarray, strided: bool = False) -> StepCoverage:
    """``strided``: the topic keeps every stride-th step, the stride its smallest spacing."""
    if steps.size == 0:
        return StepCoverage(0, None, None, 0, 0)
    distinct = np.unique(steps)
    spacing = np.diff(distinct)
    stride = int(spacing.min()) if strided and spacing.size else 1
    first, last = int(distinct[0]), int(distinct[-1])
    return StepCoverage(int(steps.size), first, last, int(steps.size - distinct.size),
                        (last - first) // stride + 1 - distinct.size, stride)


def _series(rows: Sequence[TimedMessage], fields: Sequence[str]) -> Dict[str, np.ndarray]:
    """Scalar ``fields`` of a status topic over time, with ``t`` = header stamp [s]."""
    series = {'t': np.array([_stamp_ns(message) * 1e-9 for _, _, message in rows])}
    for name in fields:
        series[name] = np.array([getattr(message, name) for _, _, message in rows], dtype=float)
    return series


def _final(rows: Sequence[TimedMessage], fields: Sequence[str]) -> Optional[Dict[str, object]]:
    """``fields`` of the last message (arrays as lists), None without messages."""
    if not rows:
        return None
    values = {name: getattr(rows[-1][2], name) for name in fields}
    return {name: value if isinstance(value, (bool, int, float, str)) else list(value)
            for name, value in values.items()}


def _nominal_model(rows: Sequence[TimedMessage]) -> RobotModel:
    if not rows:
        raise BagError(f'{ROBOT_DESCRIPTION} has no message: no model for forward kinematics')
    try:
        return RobotModel.from_urdf_string(rows[-1][2].data)
    except ValueError as error:
        raise BagError(f'{ROBOT_DESCRIPTION}: {error}') from error


def _tip_positions(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """(K, 3) FK(q_k) [m], position of the model's tip frame; NaN where q_k is missing."""
    tips = np.full((q.shape[0], 3), np.nan)
    for k in np.flatnonzero(np.isfinite(q).all(axis=1)):
        tips[k] = model.tip_position(q[k])
    return tips


def _read(path: Path) -> Tuple[BagInfo, Dict[str, List[TimedMessage]]]:
    """(BagInfo, {topic: messages}) of the analysed topics; an absent optional topic: []."""
    try:
        info = read_info(path)
        missing = [topic for topic in REQUIRED_TOPICS if topic not in info.topics]
        if missing:
            raise BagError(f'{path}: not a recording of the graph: no topic {", ".join(missing)}')
        present = [topic for topic in OPTIONAL_TOPICS if topic in info.topics]
        topics = read_topics(path, REQUIRED_TOPICS + tuple(present))
        for topic, field in BATCHES.items():
            topics[topic] = [(log_time, publish_time, element)
                             for log_time, publish_time, batch in topics.get(topic, [])
                             for element in getattr(batch, field)]
        return info, {topic: topics.get(topic, []) for topic in REQUIRED_TOPICS + OPTIONAL_TOPICS}
    except OSError as error:
        raise BagError(f'{path}: cannot read: {error}') from error


def load_run(path: PathLike) -> Run:
    """Read a bag of the graph (one pass over its messages) into a :class:`Run`.

    Raises BagError if the file is not a readable bag, lacks one of :data:`REQUIRED_TOPICS`, has
    no ground truth on the step grid or holds arrays that do not fit the joints.
    """
    path = Path(path)
    info, topics = _read(path)
    origin, period = _origin_and_period(topics[JOINT_STATES])
    steps = {topic: _steps(topics[topic], origin, period) for topic in STEP_TOPICS}
    grid = _Grid(origin, period, 1 + max(int(k.max()) for k in steps.values() if k.size),
                 tuple(topics[JOINT_STATES][0][2].name))

    def joints(topic: str, name: str) -> np.ndarray:
        return grid.place(grid.joint_field(topic, topics[topic], name), steps[topic])

    truth = {name: joints(GROUND_TRUTH, name)
             for name in ('position', 'qdd_mean', 'qdd_start', 'mismatch_torque')}
    attached = grid.place(np.array([message.payload_attached for _, _, message
                                    in topics[GROUND_TRUTH]], dtype=float), steps[GROUND_TRUTH])
    with_truth = np.flatnonzero(np.isfinite(attached))
    if with_truth.size == 0:
        raise BagError(f'{GROUND_TRUTH} has no message on the step grid')
    samples = topics[SAMPLES]
    usable = np.array([message.usable for _, _, message in samples], dtype=bool)
    reasons, counts = np.unique([message.unusable_reason for _, _, message in samples
                                 if not message.usable], return_counts=True)
    gramian = grid.joint_field(SAMPLES, [row for row, ok in zip(samples, usable) if ok],
                               'qdd_gramian')
    sample_ends = _steps(samples, origin, period, _next_stamp_ns) - 1
    windows = np.unique(sample_ends - steps[SAMPLES] + 1)
    if windows.size > 1 or (windows.size and windows[0] < 1):
        raise BagError(f'{SAMPLES} has samples over windows of {windows.min()} to {windows.max()} '
                       'steps; expected one window length >= 1')
    reference = joints(REFERENCE, 'position')
    applied = topics[APPLIED_COMMAND]
    held = np.array([message.hold for _, _, message in applied], dtype=bool)
    command_age = np.where(held, np.nan, np.array(
        [_stamp_ns(message) - _command_stamp_ns(message) for _, _, message in applied],
        dtype=float) * 1e-9)
    model = _nominal_model(topics[ROBOT_DESCRIPTION])
    statistics = info.recorder_statistics()
    log_times = [log_time for log_time, _, _ in topics[JOINT_STATES]]
    return Run(
        path=path, joint_names=grid.joints, period=period * 1e-9, steps=int(with_truth[-1]) + 1,
        t=(origin + period * np.arange(grid.size)) * 1e-9,
        q_measured=joints(JOINT_STATES, 'position'), q_reference=reference,
        q_true=truth['position'], qdd_mean=truth['qdd_mean'], qdd_start=truth['qdd_start'],
        mismatch_torque=truth['mismatch_torque'], payload_attached=attached == 1,
        qdd_desired=joints(TORQUE_COMMAND, 'qdd_desired'),
        tau_command=joints(TORQUE_COMMAND, 'effort'),
        tau_applied=np.vstack([joints(JOINT_STATES, 'effort')[1:], np.full((1, len(grid.joints)),
                                                                           np.nan)]),
        command_age=grid.place(command_age, steps[APPLIED_COMMAND]),
        held=grid.place(held.astype(float), steps[APPLIED_COMMAND]) == 1,
        compensation=joints(TORQUE_COMMAND, 'compensation'),
        qdd_gramian=grid.place(gramian, sample_ends[usable]),
        sample_window=int(windows[0]) if windows.size else 1,
        unusable_samples=dict(zip(reasons.tolist(), counts.tolist())),
        effort_limit=model.limits.effort[_columns(ROBOT_DESCRIPTION, model.joint_names,
                                                  grid.joints)],
        tip_frame=model.tip_frame, tip_reference=_tip_positions(model, reference),
        tip_true=_tip_positions(model, truth['position']),
        learner=_series(topics[LEARNER_STATUS], _LEARNER_SERIES),
        controller=_series(topics[CONTROLLER_STATUS], _CONTROLLER_SERIES),
        mpc=_series(topics[ACCELERATION_COMMAND], _MPC_SERIES),
        plant=_series(topics[PLANT_STATUS], _PLANT_SERIES),
        final_status={topic: _final(topics[topic], fields)
                      for topic, fields in _FINAL_FIELDS.items()},
        coverage={topic: _coverage(k, topic == SAMPLES) for topic, k in steps.items()},
        message_counts=dict(info.message_counts),
        recorder_drops=None if statistics is None
        else {topic: stats.dropped for topic, stats in statistics.items()},
        finished=info.finished, wall_span=(max(log_times) - min(log_times)) * 1e-9)
