"""Metrics and figures of one recorded run, from its bag alone.

    fl_bag analyze BAG [--out DIR] [--last SECONDS] [--json-only] [--label NAME]

writes ``DIR/metrics.json`` (default ``DIR`` = ``<bag stem>_analysis/`` beside the bag) and PNG
figures, and prints a summary. Exit status 0, or 2 for an unreadable bag or a bad request.

Python API: :func:`fl_sim.recorded_run.load_run` (bag → :class:`~fl_sim.recorded_run.Run`),
:func:`fl_sim.run_metrics.analyze` (Run → JSON-able metrics),
:func:`fl_sim.run_figures.write_plots` (Run, metrics → PNG files), :func:`main` (this command).
"""

import argparse
import json
import sys
from pathlib import Path
from typing import List, Optional, Sequence

from fl_sim.bag import BagError
from fl_sim.bag_cli import _table
from fl_sim.recorded_run import load_run
from fl_sim.run_figures import write_plots
from fl_sim.run_metrics import RECOVERY_FACTOR, RECOVERY_TARGET, analyze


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
