"""Figures of one recorded run as PNG files (:func:`write_plots`): joint errors (the paper's
Fig. 4), the Cartesian path and error (Fig. 5), q̈_d against the true q̈ (supplementary Fig. 1),
the learned compensation against the true mismatch, and the Gramian estimate's error.
"""

from pathlib import Path
from typing import List, Mapping, Optional, Sequence, Tuple

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from fl_sim.recorded_run import Run
from fl_sim.run_metrics import SERIES_WINDOW, moving_joints, rms, window_mean

FEATURED_JOINTS = 3       # joints drawn in the acceleration and compensation figures
LOG_FLOOR = 1e-12         # [rad/s²] errors drawn on log axes are at least this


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
    strength = rms(run.mismatch_torque[:, moving])
    return sorted(moving[np.argsort(-np.nan_to_num(strength))[:count]].tolist())


def _plot_joint_errors(run: Run, metrics: dict, events: Mapping[str, float]) -> Tuple[Figure, str]:
    """Paper Fig. 4: q_d − q (true) per joint [mrad]."""
    figure, axes = _figure(len(run.joint_names))
    last_rms = metrics['tracking']['true']['last']['rms_mrad']
    for j, (name, ax) in enumerate(zip(run.joint_names, axes[:, 0])):
        ax.plot(run.t, (run.q_reference[:, j] - run.q_true[:, j]) * 1e3, linewidth=0.8)
        _decorate(ax, f'{name}: RMS over the last {metrics["window"]["last_s"]:g} s '
                      f'{last_rms[j]:.3g} mrad', 'q_d − q [mrad]', events)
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
    relative error per window, the GP's active set size and what its calls cost."""
    joints = featured_joints(run)
    figure, axes = _figure(len(joints) + 3)
    _plot_featured(run, axes, joints, {'true mismatch': run.mismatch_torque,
                                       'GP compensation f': run.compensation}, 'torque [N m]', events)
    windows = metrics['compensation']['windows']
    _plot_windows(axes[-3, 0], windows, {'‖f − mismatch‖ / ‖mismatch‖': windows['relative_error']})
    _decorate(axes[-3, 0], f'relative error per {SERIES_WINDOW:g} s window', '[-]', events)
    learner = run.learner
    axes[-2, 0].step(learner['t'], learner['active_set_size'], where='post',
                     label='active set size')
    _decorate(axes[-2, 0], 'GP active set (learner status)', 'points', events)
    for color, (series, name, label) in enumerate(((run.controller, 'predict_time', 'predict'),
                                                   (learner, 'update_time', 'update'))):
        for suffix, style in (('', '-'), ('_p99', ':')):
            axes[-1, 0].step(series['t'], series[f'{name}_us{suffix}'], style, where='post',
                             color=f'C{color}',
                             label=f'{label}, {"last" if not suffix else "p99 of the period"}')
    _decorate(axes[-1, 0], 'GP cost per call, all joints (controller and learner status)', '[µs]',
              events, log=bool((learner['update_time_us_p99'] > 0).any()))
    return figure, 'learned compensation against the true model mismatch'


def _plot_gramian(run: Run, metrics: dict, events: Mapping[str, float]) -> Tuple[Figure, str]:
    """|q̈_g − q̈_mean| and |q̈_g − q̈(t_k)| per joint over the usable samples, log scale (at least
    LOG_FLOOR so that exact estimates stay visible)."""
    figure, axes = _figure(2)
    for ax, truth, name in ((axes[0, 0], run.qdd_mean, 'mean q̈ over the sample window (its definition)'),
                            (axes[1, 0], run.qdd_start, 'q̈(t_i) at the steps\' start, window mean')):
        error = np.maximum(np.abs(run.qdd_gramian - window_mean(truth, run.sample_window)), LOG_FLOOR)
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
    ``metrics`` is :func:`fl_sim.run_metrics.analyze`'s result (its optional ``label`` titles the figures)."""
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
