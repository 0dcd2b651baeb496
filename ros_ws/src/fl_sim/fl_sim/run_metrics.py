"""Metrics of one recorded run (:func:`analyze`): tracking and Cartesian error, Gramian
acceleration error, FL accuracy (q̈_d against q̈), GP compensation against the true mismatch,
learner, MPC and timing figures, and the response to step events such as a payload.

Errors are of the true joint positions (ground truth) against the reference; "last" is the
final window of ``last_seconds``.
"""

from typing import Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from fl_learning.topics import DATASET_STATUS, JOINT_STATES, LEARNER_STATUS, PLANT_STATUS
from fl_msgs.msg import AccelerationCommand
from fl_sim.bag import BagError
from fl_sim.recorded_run import Run

MOVING_AMPLITUDE = 1e-6   # [rad] a joint moves if its reference amplitude exceeds this
SERIES_WINDOW = 1.0       # [s] width of the windows of the evolution series
PRE_EVENT_WINDOW = 2.0    # [s] error level before a step event is the RMS over this
RECOVERY_WINDOW = 0.5     # [s] moving RMS of the recovery test
RECOVERY_FACTOR = 2.0     # recovered: moving RMS stays ≤ this × the pre-event level ...
RECOVERY_TARGET = 5.0     # [s] ... from at most this long after the event
MPC_STATUS = ('SOLVED', 'FALLBACK', 'FAILED', 'INITIAL')
COMMANDS_AFTER = 0.5      # [s] the start of a run not counted in the command figures


def rms(x: np.ndarray, axis: Optional[int] = 0) -> np.ndarray:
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
    return {f'rms_{unit}': rms(error) * scale, f'max_{unit}': _max_abs(error) * scale}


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


def window_mean(values: np.ndarray, steps: int) -> np.ndarray:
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
            'vs_mean': _stats(run.qdd_gramian - window_mean(run.qdd_mean, run.sample_window), 'rad_s2'),
            'vs_start': _stats(run.qdd_gramian - window_mean(run.qdd_start, run.sample_window),
                               'rad_s2')}


def _fl(run: Run, last: np.ndarray) -> dict:
    """Exactness of the feedback linearization: e = q̈_d − q̈_mean [rad/s²], RMS per joint and
    over all joints; 0 for exact FL. Also per window of SERIES_WINDOW."""
    error = run.qdd_desired - run.qdd_mean

    def measure(rows: object) -> dict:
        return {'rms_rad_s2': rms(error[rows]), 'rms_all_rad_s2': rms(error[rows], None)}

    return {**_whole_and_last(measure, last),
            'windows': _window_series(run, rms_all_rad_s2=lambda w: rms(error[w], None),
                                      rms_rad_s2=lambda w: rms(error[w]))}


def _compensation(run: Run, last: np.ndarray) -> dict:
    """Learned compensation f against the true mismatch torque m of the same step [N m]: RMS of
    f − m and of m per joint, their ratio, and the relative error sqrt(Σ(f − m)²) / sqrt(Σ m²)
    over steps and joints; also per window of SERIES_WINDOW."""
    error = run.compensation - run.mismatch_torque

    def measure(rows: object) -> dict:
        error_rms, mismatch_rms = rms(error[rows]), rms(run.mismatch_torque[rows])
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
    """The learner's last status, and its update times [µs] and the controller's predict times
    over the statuses sent after it received its first sample (median = p50, max; the p99
    fields: their max); None without a learner."""
    final = run.final_status[LEARNER_STATUS]
    if final is None:
        return None
    learning = run.learner['samples_received'] > 0
    controller = run.controller
    learnt = controller['model_version'] > 0   # the controller has a learnt version
    return {**final,
            'predict_time_us': _spread(controller['predict_time_us'][learnt], (50,)),
            'update_time_us': _spread(run.learner['update_time_us'][learning], (50,)),
            'predict_time_us_p99_max': _max_abs(controller['predict_time_us_p99'][learnt]),
            'update_time_us_p99_max': _max_abs(run.learner['update_time_us_p99'][learning])}


#: [s] a command answering a state at most this old counts as fresh in realtime (the state of
#: its step or one of the two before, at 1 kHz)
FRESH_AGE = 2e-3
#: [N m] the applied torque equals the command's (saturated at the effort limits) to this
EFFORT_MATCH = 1e-9


def _commands(run: Run, after: float) -> dict:
    """Which command the plant applied over each step from ``after`` [s] of the run on (the
    first steps of a realtime run are the graph starting): the share of steps with a command
    answering a state at most FRESH_AGE old whose torque (saturated) is the torque the plant
    reports having applied, the share held, and the commands' ages [ms]."""
    rows = np.flatnonzero((run.t >= run.t[0] + after) & (np.arange(run.t.size) < run.steps))
    age = run.command_age[rows]
    answered = np.rint(age / run.period)                     # steps back to the state answered
    source = rows - np.nan_to_num(answered, nan=-1).astype(int)
    valid = np.isfinite(age) & (source >= 0) & (source <= rows)
    effort = run.effort_limit
    command = np.full((rows.size, len(run.joint_names)), np.nan)
    command[valid] = np.clip(run.tau_command[source[valid]], -effort, effort)
    matches = valid & (np.abs(command - run.tau_applied[rows]) <= EFFORT_MATCH).all(axis=1)
    steps = max(rows.size, 1)
    return {'from_s': after, 'steps': int(rows.size),
            'fresh_fraction': float((matches & (age <= FRESH_AGE + 1e-12)).sum() / steps),
            'held_fraction': float(run.held[rows].sum() / steps),
            'age_ms': _spread(age[np.isfinite(age)] * 1e3, (50, 99))}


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
    level = float(rms(before))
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
        'commands': _commands(run, COMMANDS_AFTER),
        'events': {name: _step_response(run, time) for name, time in events.items()},
    })
