"""Metrics and figures of one recorded run, from its bag alone.

    fl_bag analyze BAG [--out DIR] [--last SECONDS] [--json-only] [--label NAME]

writes ``DIR/metrics.json`` (default ``DIR`` = ``<bag stem>_analysis/`` beside the bag) and PNG
figures, and prints a summary. Exit status 0, or 2 for an unreadable bag or a bad request.

Every per-step quantity lives on the plant's step grid t_k = t_0 + k T (k = 0 … K−1, t_0 and T
from the /joint_states header stamps): a 1 kHz message with stamp t_k fills row k, a step without
one is NaN. The plant steps k = 0 … N−1 carry ground truth; /joint_states, /fl/reference and
/fl/torque_command also have the final state k = N.

Python API: :func:`load_run` (bag → :class:`Run`), :func:`analyze` (Run → JSON-able metrics),
:func:`write_plots` (Run, metrics → PNG files), :func:`main` (the command line).
"""

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from fl_learning.robot_model import RobotModel
from fl_msgs.msg import AccelerationCommand
from fl_sim.bag_cli import _table
from fl_sim.mcap_bag import (BagError, BagInfo, PathLike, TimedMessage, read_info,
                             read_topics)

JOINT_STATES = '/joint_states'
REFERENCE = '/fl/reference'
TORQUE_COMMAND = '/fl/torque_command'
GROUND_TRUTH = '/fl_sim/ground_truth'
SAMPLES = '/fl/samples'
APPLIED_COMMAND = '/fl_sim/applied_command'
ACCELERATION_COMMAND = '/fl/acceleration_command'
LEARNER_STATUS = '/fl/learner_status'
PLANT_STATUS = '/fl_sim/plant_status'
DATASET_STATUS = '/fl/dataset_status'
ROBOT_DESCRIPTION = '/robot_description'
REQUIRED_TOPICS = (JOINT_STATES, REFERENCE, TORQUE_COMMAND, GROUND_TRUTH, ROBOT_DESCRIPTION)
OPTIONAL_TOPICS = (SAMPLES, APPLIED_COMMAND, ACCELERATION_COMMAND, LEARNER_STATUS, PLANT_STATUS,
                   DATASET_STATUS)
STEP_TOPICS = (JOINT_STATES, REFERENCE, TORQUE_COMMAND, GROUND_TRUTH, SAMPLES, APPLIED_COMMAND)

MOVING_AMPLITUDE = 1e-6   # [rad] a joint moves if its reference amplitude exceeds this
SERIES_WINDOW = 1.0       # [s] width of the windows of the evolution series
PRE_EVENT_WINDOW = 2.0    # [s] error level before a step event is the RMS over this
RECOVERY_WINDOW = 0.5     # [s] moving RMS of the recovery test
RECOVERY_FACTOR = 2.0     # recovered: moving RMS stays ≤ this × the pre-event level ...
RECOVERY_TARGET = 5.0     # [s] ... from at most this long after the event
FEATURED_JOINTS = 3       # joints drawn in the acceleration and compensation figures
LOG_FLOOR = 1e-12         # [rad/s²] errors drawn on log axes are at least this
MPC_STATUS = ('SOLVED', 'FALLBACK', 'FAILED', 'INITIAL')


# --------------------------------------------------------------------------------------------
# The run: numpy arrays on the step grid
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class StepCoverage:
    """How a 1 kHz topic covers the step grid: ``count`` messages on steps first … last."""

    count: int
    first_step: Optional[int]
    last_step: Optional[int]
    duplicates: int   # messages beyond the first on a step
    missing: int      # steps in [first_step, last_step] without a message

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
    compensation: np.ndarray      # (K, n) GP compensation f of the torque command [N m]
    qdd_gramian: np.ndarray       # (K, n) q̈_g of the usable learning samples, at the last step of
                                  # their window [rad/s²]
    sample_window: int            # transitions per learning sample (the dataset's sample_window)
    unusable_samples: Mapping[str, int]  # reason -> count of samples marked unusable
    tip_frame: str
    tip_reference: np.ndarray     # (K, 3) FK(q_d) of the nominal model [m]
    tip_true: np.ndarray          # (K, 3) FK(q_true) of the nominal model [m]
    learner: Mapping[str, np.ndarray]  # /fl/learner_status series: 't' [s] and fields
    mpc: Mapping[str, np.ndarray]      # /fl/acceleration_command series: 't' [s] and fields
    plant: Mapping[str, np.ndarray]    # /fl_sim/plant_status series: 't' [s] and fields
    final_status: Mapping[str, Mapping[str, object]]  # topic -> fields of its last status message
    coverage: Mapping[str, StepCoverage]  # 1 kHz topic -> how it covers the step grid
    message_counts: Mapping[str, int]     # every topic of the bag
    recorder_drops: Optional[Mapping[str, int]]  # None: the recording did not finish
    finished: bool                # the bag file is complete (footer present)
    wall_span: float              # log-time span of /joint_states [s, wall clock]


_LEARNER_SERIES = ('samples_received', 'active_set_size', 'predict_time_us', 'update_time_us',
                   'predict_time_us_p99', 'update_time_us_p99')
_MPC_SERIES = ('solve_time_us', 'status', 'iterations')
_PLANT_SERIES = ('real_time_factor',)
_FINAL_FIELDS = {
    LEARNER_STATUS: ('model', 'learning_enabled', 'compensation_enabled', 'samples_received',
                     'samples_rejected', 'samples_absorbed', 'active_set_size',
                     'active_set_capacity', 'hyperparameter_fits', 'inputs_rejected',
                     'last_rejection', 'residual_rms', 'target_rms'),
    PLANT_STATUS: ('mode', 'steps', 'commands_received', 'commands_rejected', 'commands_late',
                   'steps_held', 'steps_saturated', 'deadline_misses', 'real_time_factor',
                   'holding', 'finished'),
    DATASET_STATUS: ('transitions', 'samples_published', 'samples_unusable', 'inputs_rejected',
                     'drop_reasons', 'drop_counts'),
}


def _stamp_ns(message: object) -> int:
    return message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec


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


def _coverage(steps: np.ndarray) -> StepCoverage:
    if steps.size == 0:
        return StepCoverage(0, None, None, 0, 0)
    distinct = np.unique(steps).size
    first, last = int(steps.min()), int(steps.max())
    return StepCoverage(int(steps.size), first, last, int(steps.size - distinct),
                        last - first + 1 - distinct)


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
        compensation=joints(TORQUE_COMMAND, 'compensation'),
        qdd_gramian=grid.place(gramian, sample_ends[usable]),
        sample_window=int(windows[0]) if windows.size else 1,
        unusable_samples=dict(zip(reasons.tolist(), counts.tolist())),
        tip_frame=model.tip_frame, tip_reference=_tip_positions(model, reference),
        tip_true=_tip_positions(model, truth['position']),
        learner=_series(topics[LEARNER_STATUS], _LEARNER_SERIES),
        mpc=_series(topics[ACCELERATION_COMMAND], _MPC_SERIES),
        plant=_series(topics[PLANT_STATUS], _PLANT_SERIES),
        final_status={topic: _final(topics[topic], fields)
                      for topic, fields in _FINAL_FIELDS.items()},
        coverage={topic: _coverage(k) for topic, k in steps.items()},
        message_counts=dict(info.message_counts),
        recorder_drops=None if statistics is None
        else {topic: stats.dropped for topic, stats in statistics.items()},
        finished=info.finished, wall_span=(max(log_times) - min(log_times)) * 1e-9)


# --------------------------------------------------------------------------------------------
# Metrics
# --------------------------------------------------------------------------------------------

def _rms(x: np.ndarray, axis: Optional[int] = 0) -> np.ndarray:
    """sqrt(mean(x²)) over the finite entries along ``axis`` (None: all); NaN if there are none."""
    finite = np.isfinite(x)
    with np.errstate(invalid='ignore', divide='ignore'):
        return np.sqrt(np.where(finite, x * x, 0.0).sum(axis) / finite.sum(axis))


def _max_abs(x: np.ndarray, axis: Optional[int] = 0) -> np.ndarray:
    """max |x| over the finite entries along ``axis`` (None: all); NaN if there are none."""
    finite = np.isfinite(x)
    peak = np.where(finite, np.abs(x), -np.inf).max(axis, initial=-np.inf)
    return np.where(finite.any(axis), peak, np.nan)


def _stats(error: np.ndarray, unit: str, scale: float = 1.0) -> Dict[str, np.ndarray]:
    """``rms_<unit>`` and ``max_<unit>``: RMS and max |error| × scale over the steps (axis 0)."""
    return {f'rms_{unit}': _rms(error) * scale, f'max_{unit}': _max_abs(error) * scale}


def _whole_and_last(measure: Callable[[object], dict], last: np.ndarray) -> Dict[str, dict]:
    """``measure(rows)`` of the steps of the whole run and of the ``last`` steps (a mask)."""
    return {'whole': measure(slice(None)), 'last': measure(last)}


def _relative_error(error: np.ndarray, truth: np.ndarray) -> float:
    """sqrt(Σ e²) / sqrt(Σ y²) over every entry where both are finite (NaN if Σ y² = 0)."""
    both = np.isfinite(error) & np.isfinite(truth)
    with np.errstate(invalid='ignore', divide='ignore'):
        return float(np.sqrt(np.where(both, error ** 2, 0).sum()
                             / np.where(both, truth ** 2, 0).sum()))


def _last_window(run: Run, seconds: float) -> Tuple[np.ndarray, float]:
    """(mask of the steps in the last ``seconds`` of the run, the window length used [s]).

    The run ends at t_N = t_{N−1} + T; the window is t_k ≥ t_N − seconds, shortened to the run.
    """
    if not (np.isfinite(seconds) and seconds > 0):
        raise ValueError(f'the last window must be a positive number of seconds, got {seconds}')
    end = run.t[run.steps - 1] + run.period
    used = min(seconds, end - run.t[0])
    return run.t >= end - used - run.period / 2, float(used)


def _windows(run: Run, width: float = SERIES_WINDOW) -> List[slice]:
    """Consecutive windows of ``width`` [s] over the plant steps 0 … N−1 (the last may be
    shorter)."""
    size = max(1, int(round(width / run.period)))
    return [slice(start, min(start + size, run.steps)) for start in range(0, run.steps, size)]


def _window_series(run: Run, **columns: Callable[[slice], np.ndarray]) -> Dict[str, list]:
    """Per window of :func:`_windows`: its start and end [s] and each named measure of it."""
    windows = _windows(run)
    series = {'t_start_s': [run.t[w.start] for w in windows],
              't_end_s': [run.t[w.stop - 1] + run.period for w in windows]}
    series.update({name: [measure(w) for w in windows] for name, measure in columns.items()})
    return series


def moving_joints(run: Run) -> np.ndarray:
    """(n,) bool: joints whose reference amplitude (max − min) / 2 exceeds MOVING_AMPLITUDE."""
    return amplitude(run.q_reference) > MOVING_AMPLITUDE


def amplitude(q: np.ndarray) -> np.ndarray:
    """(max − min) / 2 of each column [rad]."""
    return (np.nanmax(q, axis=0) - np.nanmin(q, axis=0)) / 2


def _tracking(run: Run, last: np.ndarray) -> dict:
    """Joint position error e = q_d − q [rad, and mrad], q true and measured; the norm over the
    moving joints ‖e‖ [mrad]."""
    moving = moving_joints(run)

    def measures(error: np.ndarray) -> Callable[[object], dict]:
        return lambda rows: {**_stats(error[rows], 'rad'), **_stats(error[rows], 'mrad', 1e3),
                             **_stats(np.linalg.norm(error[rows][:, moving], axis=1),
                                      'norm_mrad', 1e3)}

    return {'joints': list(run.joint_names), 'moving': moving,
            'reference_amplitude_rad': amplitude(run.q_reference),
            'true': _whole_and_last(measures(run.q_reference - run.q_true), last),
            'measured': _whole_and_last(measures(run.q_reference - run.q_measured), last)}


def _cartesian(run: Run, last: np.ndarray) -> dict:
    """Tip position error p(q) − p(q_d) of the nominal model's forward kinematics [mm]: x, y, z
    and the 3-D norm."""
    error = run.tip_true - run.tip_reference

    def measure(rows: object) -> dict:
        return {**_stats(error[rows], 'mm', 1e3),
                **_stats(np.linalg.norm(error[rows], axis=1), 'norm_mm', 1e3)}

    return {'frame': run.tip_frame, **_whole_and_last(measure, last)}


def _window_mean(values: np.ndarray, steps: int) -> np.ndarray:
    """Row k: the mean of rows k − steps + 1 … k (a sample's window ending at k); NaN before."""
    if steps == 1:
        return values
    means = np.full(values.shape, np.nan)
    means[steps - 1:] = sliding_window_view(values, steps, axis=0).mean(axis=-1)
    return means


def _gramian(run: Run) -> dict:
    """Gramian acceleration estimate of the usable samples against the truth over each sample's
    window [rad/s²]: q̈_g − mean q̈ (exact up to encoder noise) and q̈_g − mean of q̈(t_i)."""
    return {'usable_samples': int(np.isfinite(run.qdd_gramian).all(axis=1).sum()),
            'unusable_samples': dict(run.unusable_samples),
            'sample_window': run.sample_window,
            'vs_mean': _stats(run.qdd_gramian - _window_mean(run.qdd_mean, run.sample_window), 'rad_s2'),
            'vs_start': _stats(run.qdd_gramian - _window_mean(run.qdd_start, run.sample_window),
                               'rad_s2')}


def _fl(run: Run, last: np.ndarray) -> dict:
    """Exactness of the feedback linearization: e = q̈_d − q̈_mean [rad/s²], RMS per joint and
    over all joints; 0 for exact FL. Also per window of SERIES_WINDOW."""
    error = run.qdd_desired - run.qdd_mean

    def measure(rows: object) -> dict:
        return {'rms_rad_s2': _rms(error[rows]), 'rms_all_rad_s2': _rms(error[rows], None)}

    return {**_whole_and_last(measure, last),
            'windows': _window_series(run, rms_all_rad_s2=lambda w: _rms(error[w], None),
                                      rms_rad_s2=lambda w: _rms(error[w]))}


def _compensation(run: Run, last: np.ndarray) -> dict:
    """Learned compensation f against the true mismatch torque m of the same step [N m]: RMS of
    f − m and of m per joint, their ratio, and the relative error sqrt(Σ(f − m)²) / sqrt(Σ m²)
    over steps and joints; also per window of SERIES_WINDOW."""
    error = run.compensation - run.mismatch_torque

    def measure(rows: object) -> dict:
        error_rms, mismatch_rms = _rms(error[rows]), _rms(run.mismatch_torque[rows])
        with np.errstate(invalid='ignore', divide='ignore'):
            ratio = error_rms / mismatch_rms
        return {'error_rms_nm': error_rms, 'mismatch_rms_nm': mismatch_rms, 'ratio': ratio,
                'relative_error': _relative_error(error[rows], run.mismatch_torque[rows])}

    return {**_whole_and_last(measure, last),
            'windows': _window_series(run, relative_error=lambda w: _relative_error(
                error[w], run.mismatch_torque[w]))}


def _spread(values: np.ndarray, percentiles: Sequence[float] = (50, 99)) -> Dict[str, float]:
    """``p<q>`` percentiles and ``max`` of ``values`` (NaN without values)."""
    if values.size == 0:
        return {**{f'p{q:g}': np.nan for q in percentiles}, 'max': np.nan}
    return {**{f'p{q:g}': np.percentile(values, q) for q in percentiles}, 'max': values.max()}


def _learner(run: Run) -> Optional[dict]:
    """The learner's last status, and its predict / update times [µs] over the statuses sent
    after it received its first sample (median = p50, max; the p99 fields: their max)."""
    final = run.final_status[LEARNER_STATUS]
    if final is None:
        return None
    learning = run.learner['samples_received'] > 0
    return {**final, **{name: _spread(run.learner[name][learning], (50,)) for name in
                        ('predict_time_us', 'update_time_us')},
            **{f'{name}_max': _max_abs(run.learner[name][learning]) for name in
               ('predict_time_us_p99', 'update_time_us_p99')}}


def _mpc(run: Run) -> dict:
    """Plans by status, and solve time [µs] and iterations of the plans that ran the solver
    (every status but INITIAL)."""
    status = run.mpc['status']
    counts = {name: int((status == getattr(AccelerationCommand, f'STATUS_{name}')).sum())
              for name in MPC_STATUS}
    solved = status != AccelerationCommand.STATUS_INITIAL
    return {'plans': int(status.size), 'status': {**counts, 'UNKNOWN': status.size -
                                                  sum(counts.values())},
            'solve_time_us': _spread(run.mpc['solve_time_us'][solved]),
            'iterations': _spread(run.mpc['iterations'][solved])}


def _timing(run: Run) -> dict:
    """Sim and wall span of /joint_states and their ratio, the real-time factor; the plant's,
    recorder's and dataset node's counters; how each 1 kHz topic covers the steps."""
    states = run.coverage[JOINT_STATES]
    sim = (states.last_step - states.first_step) * run.period
    plant = run.final_status[PLANT_STATUS]
    dataset = run.final_status[DATASET_STATUS]
    drops = run.recorder_drops
    return {
        'period_s': run.period, 'steps': run.steps, 'sim_duration_s': sim,
        'wall_duration_s': run.wall_span,
        'real_time_factor': sim / run.wall_span if run.wall_span > 0 else np.nan,
        'plant': None if plant is None else {
            **plant, 'real_time_factor_median': np.median(run.plant['real_time_factor'])},
        'recorder': {'bag_finished': run.finished, 'drops': drops,
                     'drops_total': None if drops is None else sum(drops.values())},
        'dataset': None if dataset is None else {
            **{name: value for name, value in dataset.items() if not name.startswith('drop_')},
            'drops': dict(zip(dataset['drop_reasons'], dataset['drop_counts'])),
            'drops_total': sum(dataset['drop_counts'])},
        'messages': dict(run.message_counts),
        'step_topics': {topic: {**vars(coverage), 'one_per_step': coverage.one_per_step}
                        for topic, coverage in run.coverage.items()},
        'all_one_per_step': all(c.one_per_step for c in run.coverage.values() if c.count),
    }


def payload_events(run: Run) -> Dict[str, float]:
    """``{'payload_attached': t [s]}`` of the first step whose ground truth has the payload
    attached after a step without; {} if it never switches."""
    attached = run.payload_attached
    known = np.isfinite(run.q_true).all(axis=1)
    switches = np.flatnonzero(attached[1:] & ~attached[:-1] & known[:-1]) + 1
    return {'payload_attached': float(run.t[switches[0]])} if switches.size else {}


def _moving_rms(x: np.ndarray, width: int) -> np.ndarray:
    """Trailing moving RMS: sqrt(mean(x_j², j ∈ (k − width, k])) over the finite x_j (a shorter
    window at the start)."""
    finite = np.isfinite(x)
    squares = np.concatenate(([0.0], np.cumsum(np.where(finite, x * x, 0.0))))
    counts = np.concatenate(([0], np.cumsum(finite)))
    stop = np.arange(1, x.size + 1)
    start = np.maximum(stop - width, 0)
    with np.errstate(invalid='ignore', divide='ignore'):
        return np.sqrt((squares[stop] - squares[start]) / (counts[stop] - counts[start]))


def _step_response(run: Run, time: float) -> dict:
    """:func:`step_response` of the run's moving joints at an event at ``time`` [s]."""
    if not run.t[0] <= time < run.t[run.steps - 1] + run.period:
        raise BagError(f'event at {time} s is outside the run '
                       f'[{run.t[0]}, {run.t[run.steps - 1] + run.period}) s')
    error = (run.q_reference - run.q_true)[:run.steps][:, moving_joints(run)]
    return step_response(run.t[:run.steps], error, time, run.period)


def recovered_in_time(recovery: Optional[float]) -> bool:
    """A recovery delay [s] (None: never) meets the target: at most RECOVERY_TARGET."""
    return recovery is not None and recovery <= RECOVERY_TARGET


def step_response(t: np.ndarray, error: np.ndarray, time: float, period: float) -> dict:
    """Tracking error around a step event at ``time`` [s] (e.g. the payload attaching).

    ``error``: q_d − q (K, joints) at the steps t (K,) [rad]; e_k = ‖error_k‖ [mrad]. Pre-event
    level ē: RMS of e over [time − PRE_EVENT_WINDOW, time); peak: max e from the event on.
    Recovery: the first t_r ≥ time from which the trailing RECOVERY_WINDOW moving RMS of e stays
    ≤ RECOVERY_FACTOR · ē until the end; its delay t_r − time [s] (None if the moving RMS ends
    above the threshold).
    """
    error = np.linalg.norm(error, axis=1) * 1e3
    event = int(np.searchsorted(t, time - period / 2))
    before = error[(t >= time - PRE_EVENT_WINDOW) & (t < time)]
    level = float(_rms(before))
    after = error[event:]
    moving = _moving_rms(error, max(1, int(round(RECOVERY_WINDOW / period))))[event:]
    above = np.flatnonzero(~(moving <= RECOVERY_FACTOR * level))
    if above.size == 0:
        recovery = 0.0
    elif above[-1] == after.size - 1:
        recovery = None
    else:
        recovery = float(t[event + above[-1] + 1] - time)
    peak = int(np.nanargmax(after)) if np.isfinite(after).any() else None
    return {
        'time_s': time, 'step': event, 'pre_window_s': PRE_EVENT_WINDOW,
        'pre_rms_mrad': level, 'peak_mrad': None if peak is None else after[peak],
        'peak_time_s': None if peak is None else t[event + peak],
        'recovery_window_s': RECOVERY_WINDOW, 'threshold_mrad': RECOVERY_FACTOR * level,
        'recovery_time_s': recovery, 'observed_after_s': t[-1] + period - time,
        f'recovered_within_{RECOVERY_TARGET:g}s': recovered_in_time(recovery),
        'final_moving_rms_mrad': moving[-1],
    }


def _plain(value: object) -> object:
    """A JSON-able copy: numpy arrays and scalars to lists, ints, floats; NaN and ±inf to None."""
    if isinstance(value, Mapping):
        return {str(key): _plain(item) for key, item in value.items()}
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (list, tuple)):
        return [_plain(item) for item in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else None
    return value


def analyze(run: Run, last_seconds: float = 5.0,
            events: Optional[Mapping[str, float]] = None) -> dict:
    """Metrics of a run as JSON-able data (plain dicts, lists, floats; None for undefined).

    ``last_seconds``: the window of the ``last`` entries (shortened to the run; must be > 0).
    ``events``: step events to evaluate, {name: t [s]}; default: the payload attaching, if the
    ground truth shows it (:func:`payload_events`). Raises ValueError for a bad window, BagError
    for an event outside the run.
    """
    last, used = _last_window(run, last_seconds)
    events = payload_events(run) if events is None else events
    return _plain({
        'bag': str(run.path), 'joints': list(run.joint_names),
        'window': {'last_s': used, 'requested_s': last_seconds, 'start_s': run.t[last][0]},
        'tracking': _tracking(run, last), 'cartesian': _cartesian(run, last),
        'gramian': _gramian(run), 'fl': _fl(run, last), 'compensation': _compensation(run, last),
        'learner': _learner(run), 'mpc': _mpc(run), 'timing': _timing(run),
        'events': {name: _step_response(run, time) for name, time in events.items()},
    })


# --------------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------------

def _figure(rows: int) -> Tuple[Figure, np.ndarray]:
    """A figure of ``rows`` axes over a shared time axis (labelled at the bottom), (rows, 1)."""
    figure = Figure(figsize=(11, 1.0 + 2.0 * rows))
    axes = figure.subplots(rows, 1, sharex=True, squeeze=False)
    axes[-1, 0].set_xlabel('t [s]')
    return figure, axes


def _layout(figure: Figure) -> None:
    """Fixed margins in inches (cheaper than matplotlib's layout engines, which redraw)."""
    height = figure.get_figheight()
    figure.subplots_adjust(left=0.08, right=0.98, bottom=0.5 / height, top=1 - 0.8 / height,
                           hspace=0.2 + 1.0 / (height - 1.2), wspace=0.25)


def _decorate(axes: Axes, title: str, ylabel: str, events: Mapping[str, float],
              xlabel: Optional[str] = None, log: bool = False) -> None:
    """Title, labels, grid, a dotted line at each event, and a legend if anything is named."""
    for name, time in events.items():
        axes.axvline(time, color='k', linestyle=':', linewidth=1, label=name)
    axes.set_title(title, y=1.0)  # a fixed position: automatic placement costs a redraw
    axes.set(ylabel=ylabel, yscale='log' if log else 'linear')
    if xlabel is not None:
        axes.set_xlabel(xlabel)
    axes.grid(alpha=0.3)
    if axes.get_legend_handles_labels()[0]:
        axes.legend(fontsize='small', ncol=4, loc='upper left')


def featured_joints(run: Run, count: int = FEATURED_JOINTS) -> List[int]:
    """The ``count`` moving joints with the largest RMS mismatch torque, in joint order."""
    moving = np.flatnonzero(moving_joints(run))
    strength = _rms(run.mismatch_torque[:, moving])
    return sorted(moving[np.argsort(-np.nan_to_num(strength))[:count]].tolist())


def _plot_joint_errors(run: Run, metrics: dict, events: Mapping[str, float]) -> Tuple[Figure, str]:
    """Paper Fig. 4: q_d − q (true) per joint [mrad]."""
    figure, axes = _figure(len(run.joint_names))
    rms = metrics['tracking']['true']['last']['rms_mrad']
    for j, (name, ax) in enumerate(zip(run.joint_names, axes[:, 0])):
        ax.plot(run.t, (run.q_reference[:, j] - run.q_true[:, j]) * 1e3, linewidth=0.8)
        _decorate(ax, f'{name}: RMS over the last {metrics["window"]["last_s"]:g} s '
                      f'{rms[j]:.3g} mrad', 'q_d − q [mrad]', events)
    return figure, 'joint position error (true position)'


def _plot_cartesian(run: Run, metrics: dict, events: Mapping[str, float]) -> Tuple[Figure, str]:
    """Paper Fig. 5: reference and actual tip path (x-y, x-z) [m] and the error p(q) − p(q_d)
    over time [mm]."""
    figure = Figure(figsize=(11, 9))
    axes = figure.subplot_mosaic([['xy', 'xz'], ['error', 'error']])
    for key, (a, b) in {'xy': (0, 1), 'xz': (0, 2)}.items():
        axes[key].plot(run.tip_reference[:, a], run.tip_reference[:, b], '--', label='reference')
        axes[key].plot(run.tip_true[:, a], run.tip_true[:, b], linewidth=0.8, label='actual')
        axes[key].set_aspect('equal', adjustable='datalim')
        _decorate(axes[key], f'tip path, {key} projection', f'{"xyz"[b]} [m]', {},
                  xlabel=f'{"xyz"[a]} [m]')
    error = (run.tip_true - run.tip_reference) * 1e3
    for axis, name in enumerate('xyz'):
        axes['error'].plot(run.t, error[:, axis], linewidth=0.8, label=name)
    axes['error'].plot(run.t, np.linalg.norm(error, axis=1), 'k', linewidth=0.8, label='‖·‖')
    _decorate(axes['error'], 'tip position error', 'p(q) − p(q_d) [mm]', events, 't [s]')
    return figure, f'Cartesian tracking ({run.tip_frame}, nominal kinematics)'


def _plot_windows(ax: Axes, series: Mapping[str, list], columns: Mapping[str, Sequence[float]]
                  ) -> None:
    """Per-window values drawn at the window centres."""
    centres = (np.array(series['t_start_s']) + np.array(series['t_end_s'])) / 2
    for label, values in columns.items():
        ax.plot(centres, np.array(values, dtype=float), 'o-', label=label)


def _plot_featured(run: Run, axes: np.ndarray, joints: Sequence[int],
                   series: Mapping[str, np.ndarray], ylabel: str,
                   events: Mapping[str, float]) -> None:
    """One axis per featured joint (the first rows of ``axes``), every (steps, n) series on it."""
    for j, ax in zip(joints, axes[:, 0]):
        for label, values in series.items():
            ax.plot(run.t, values[:, j], linewidth=0.8, label=label)
        _decorate(ax, run.joint_names[j], ylabel, events)


def _plot_acceleration(run: Run, metrics: dict, events: Mapping[str, float]
                       ) -> Tuple[Figure, str]:
    """Supplementary Fig. 1: q̈_d against the true q̈ for the featured joints, and the RMS of
    q̈_d − q̈ per window (0 for exact FL)."""
    joints = featured_joints(run)
    figure, axes = _figure(len(joints) + 1)
    _plot_featured(run, axes, joints, {'q̈_d (MPC)': run.qdd_desired,
                                       'q̈ (true, step mean)': run.qdd_mean}, 'q̈ [rad/s²]', events)
    windows = metrics['fl']['windows']
    per_joint = np.array(windows['rms_rad_s2'], dtype=float).reshape(-1, len(run.joint_names))
    _plot_windows(axes[-1, 0], windows, {'all joints': windows['rms_all_rad_s2'],
                                         **{run.joint_names[j]: per_joint[:, j] for j in joints}})
    _decorate(axes[-1, 0], f'RMS of q̈_d − q̈ per {SERIES_WINDOW:g} s window', '[rad/s²]', events,
              log=True)
    return figure, 'feedback linearization: desired against true acceleration'


def _plot_compensation(run: Run, metrics: dict, events: Mapping[str, float]
                       ) -> Tuple[Figure, str]:
    """Learned compensation f against the true mismatch torque for the featured joints, the
    relative error per window and the GP's active set size."""
    joints = featured_joints(run)
    figure, axes = _figure(len(joints) + 2)
    _plot_featured(run, axes, joints, {'true mismatch': run.mismatch_torque,
                                       'GP compensation f': run.compensation}, 'torque [N m]', events)
    windows = metrics['compensation']['windows']
    _plot_windows(axes[-2, 0], windows, {'‖f − mismatch‖ / ‖mismatch‖': windows['relative_error']})
    _decorate(axes[-2, 0], f'relative error per {SERIES_WINDOW:g} s window', '[-]', events)
    axes[-1, 0].step(run.learner['t'], run.learner['active_set_size'], where='post',
                     label='active set size')
    _decorate(axes[-1, 0], 'GP active set (learner status)', 'points', events)
    return figure, 'learned compensation against the true model mismatch'


def _plot_gramian(run: Run, metrics: dict, events: Mapping[str, float]) -> Tuple[Figure, str]:
    """|q̈_g − q̈_mean| and |q̈_g − q̈(t_k)| per joint over the usable samples, log scale (at least
    LOG_FLOOR so that exact estimates stay visible)."""
    figure, axes = _figure(2)
    for ax, truth, name in ((axes[0, 0], run.qdd_mean, 'mean q̈ over the sample window (its definition)'),
                            (axes[1, 0], run.qdd_start, 'q̈(t_i) at the steps\' start, window mean')):
        error = np.maximum(np.abs(run.qdd_gramian - _window_mean(truth, run.sample_window)), LOG_FLOOR)
        for j, joint in enumerate(run.joint_names):
            ax.plot(run.t, error[:, j], linewidth=0.6, label=joint)
        _decorate(ax, f'Gramian estimate against the true {name}; drawn at least '
                      f'{LOG_FLOOR:g}', '|q̈_g − q̈| [rad/s²]', events, log=True)
    return figure, 'Gramian acceleration estimate'


_PLOTS = {'joint_errors.png': _plot_joint_errors, 'cartesian.png': _plot_cartesian,
          'acceleration.png': _plot_acceleration, 'compensation.png': _plot_compensation,
          'gramian.png': _plot_gramian}


def write_plots(run: Run, metrics: dict, out_dir: Path) -> List[Path]:
    """Write the figures of :data:`_PLOTS` as PNG files into ``out_dir`` (created if needed);
    ``metrics`` is :func:`analyze`'s result (its optional ``label`` titles the figures)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    label = metrics.get('label') or run.path.stem
    events = {name: event['time_s'] for name, event in metrics['events'].items()}
    paths = []
    for name, plot in _PLOTS.items():
        figure, title = plot(run, metrics, events)
        figure.suptitle(f'{label}: {title}')
        _layout(figure)
        paths.append(out_dir / name)
        figure.savefig(paths[-1], dpi=100)
    return paths


# --------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------

def _number(value: Optional[float], digits: int = 3) -> str:
    return '-' if value is None else f'{value:.{digits}g}'


def summary(metrics: dict) -> str:
    """A headline, a per-joint table and one line per other section, for people."""
    return '\n'.join([_headline(metrics), '', _joint_table(metrics), '', *_findings(metrics)])


def _headline(metrics: dict) -> str:
    timing = metrics['timing']
    drops = timing['recorder']['drops_total']
    return (f'{metrics.get("label") or metrics["bag"]}: {_number(timing["sim_duration_s"], 4)} s '
            f'simulated in {_number(timing["wall_duration_s"], 4)} s (real-time factor '
            f'{_number(timing["real_time_factor"])}); bag '
            f'{"finished" if timing["recorder"]["bag_finished"] else "TRUNCATED"}, recorder '
            f'drops {"unknown" if drops is None else drops}, one message per step on every '
            f'1 kHz topic: {"yes" if timing["all_one_per_step"] else "NO"}')


def _joint_table(metrics: dict) -> str:
    tracking, fl, compensation = metrics['tracking'], metrics['fl'], metrics['compensation']
    true, last = tracking['true'], f'last {metrics["window"]["last_s"]:g} s'
    rows = [[joint, 'yes' if tracking['moving'][j] else 'no',
             _number(true['whole']['rms_mrad'][j]), _number(true['last']['rms_mrad'][j]),
             _number(true['last']['max_mrad'][j]), _number(fl['last']['rms_rad_s2'][j]),
             _number(compensation['last']['ratio'][j])]
            for j, joint in enumerate(tracking['joints'])]
    return _table(['joint', 'moving', 'RMS [mrad]', f'RMS {last}', f'max {last}',
                   f'q̈_d − q̈ RMS {last} [rad/s²]', f'RMS(f − m)/RMS(m) {last}'], rows)


def _findings(metrics: dict) -> List[str]:
    gramian, cartesian = metrics['gramian'], metrics['cartesian']
    compensation, learner, mpc = metrics['compensation'], metrics['learner'], metrics['mpc']
    last = f'last {metrics["window"]["last_s"]:g} s'
    lines = [f'tip error ‖·‖: RMS {_number(cartesian["whole"]["rms_norm_mm"])} mm, {last} '
             f'{_number(cartesian["last"]["rms_norm_mm"])} mm, max '
             f'{_number(cartesian["whole"]["max_norm_mm"])} mm',
             f'Gramian q̈_g − q̈_mean over {gramian["usable_samples"]} samples: max |·| '
             f'{_number(_max_of(gramian["vs_mean"]["max_rad_s2"]))} rad/s² '
             f'(against q̈(t_k): {_number(_max_of(gramian["vs_start"]["max_rad_s2"]))})',
             f'compensation relative error: {_number(compensation["whole"]["relative_error"])} '
             f'whole, {_number(compensation["last"]["relative_error"])} {last}']
    if learner is not None:
        lines.append(f'learner: {learner["model"]}, active set {learner["active_set_size"]}/'
                     f'{learner["active_set_capacity"]}, {learner["hyperparameter_fits"]} fits, '
                     f'{learner["samples_received"]} samples ({learner["samples_rejected"]} '
                     f'rejected)')
    lines.append(f'MPC: solve time p50 {_number(mpc["solve_time_us"]["p50"])} µs, p99 '
                 f'{_number(mpc["solve_time_us"]["p99"])} µs; ' +
                 ', '.join(f'{name} {count}' for name, count in mpc['status'].items() if count))
    for name, event in metrics['events'].items():
        recovery = event['recovery_time_s']
        lines.append(f'{name} at {event["time_s"]:.3f} s: error before '
                     f'{_number(event["pre_rms_mrad"])} mrad, peak {_number(event["peak_mrad"])} '
                     f'mrad; back within {RECOVERY_FACTOR:g}x after '
                     f'{"never" if recovery is None else f"{recovery:.3f} s"} (target '
                     f'{RECOVERY_TARGET:g} s: '
                     f'{"met" if event[f"recovered_within_{RECOVERY_TARGET:g}s"] else "missed"})')
    return lines


def _max_of(values: Sequence[Optional[float]]) -> Optional[float]:
    known = [value for value in values if value is not None]
    return max(known) if known else None


def parser() -> argparse.ArgumentParser:
    result = argparse.ArgumentParser(prog='fl_bag analyze', description=__doc__.split('\n\n')[0])
    result.add_argument('bag', type=Path)
    result.add_argument('--out', type=Path, metavar='DIR',
                        help='output directory (default: <bag stem>_analysis beside the bag)')
    result.add_argument('--last', type=float, default=5.0, metavar='SECONDS',
                        help='length of the final window of the "last" metrics (default 5)')
    result.add_argument('--json-only', '--no-plots', dest='plots', action='store_false',
                        help='write metrics.json only')
    result.add_argument('--label', help='name of the run in the figures and the summary '
                                        '(default: the bag stem)')
    return result


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``fl_bag analyze``: 0 on success, 2 for an unreadable bag or a bad request."""
    arguments = parser().parse_args(argv)
    out = arguments.out or arguments.bag.with_name(f'{arguments.bag.stem}_analysis')
    try:
        run = load_run(arguments.bag)
        metrics = {'label': arguments.label or arguments.bag.stem,
                   **analyze(run, arguments.last)}
        out.mkdir(parents=True, exist_ok=True)
        paths = [out / 'metrics.json']
        paths[0].write_text(json.dumps(metrics, indent=2, allow_nan=False) + '\n')
        if arguments.plots:
            paths += write_plots(run, metrics, out)
    except (BagError, ValueError, OSError) as error:
        print(f'fl_bag analyze: error: {error}', file=sys.stderr)
        return 2
    print(summary(metrics))
    print('\nwrote ' + '\n      '.join(str(path) for path in paths))
    return 0


if __name__ == '__main__':
    sys.exit(main())
