"""The paper's experiment and beyond, end to end (``scripts/experiment``).

Every scenario runs the whole graph (in lockstep, but for the realtime one) on the paper's task
(joints 1-6 sinusoids, joint 7 at rest; 20 % parameter deviation; viscous + Coulomb + Stribeck
friction) with the same seed, recorded to its own MCAP bag; each bag is analysed from the bag
alone (fl_sim.run_metrics); ``runs/<timestamp>/`` gets the bags, ``metrics.json``, the figures
and ``report.md`` with the targets checked. ``--readme`` replaces the README's generated results section.
"""

import argparse
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, Optional, Sequence

from fl_learning.settings import LearningSettings
from fl_sim import pingpong
from fl_sim.graph import DEFAULT_LAYOUT, LAYOUTS, GraphOptions, run_graph
from fl_sim.payload import attach_time
from fl_sim.recorded_run import load_run
from fl_sim.report import readme_section, replace_section, report_markdown, scenarios_wall
from fl_sim.run_figures import write_plots
from fl_sim.run_metrics import analyze


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    gp: str                                     # the learner's model: sparse | exact | none
    parameters: Dict[str, Dict[str, object]] = field(default_factory=dict)
    mode: str = 'lockstep'                      # the graph's: lockstep | realtime


PINGPONG_SECONDS = 3.0     # the ping-pong ceiling measured before each scenario [s]
QUICK = {'duration': 1.5, 'last': 0.5, 'ceiling': 1.0}   # --quick: the smoke version [s]
PAYLOAD_MASS = 0.5          # [kg] at the flange, 5 cm along its z axis (2 kg saturates the wrist MPC)
NOISE_POSITION = 1e-5       # σ [rad]: a 20-bit absolute encoder's quantisation step is 6e-6 rad
NOISE_VELOCITY = 1e-3       # σ [rad/s]: the noise of a velocity estimated at 1 kHz from it
NOISE_SAMPLE_WINDOW = 16    # transitions per learning sample under that noise (scripts/fl_study)
EXACT_CAPACITY = 1000       # points of the exact GP (an update costs ~35 ms at 1000)


def exact_stride(duration: float) -> int:
    """The exact GP learns from every n-th sample, n such that its capacity spans the run (the
    paper's GP keeps all data; at the learner's stride it would be full, and stop learning,
    after a fifth of a 20 s run), at least the learner's default stride."""
    settings = LearningSettings()
    return max(settings.stride, math.ceil(duration * settings.rate / EXACT_CAPACITY))


def scenarios(duration: float) -> Dict[str, Scenario]:
    """The six scenarios; the payload is attached at 60 % of the run."""
    attach = attach_time(duration)
    stride = exact_stride(duration)
    return {s.name: s for s in (
        Scenario('nominal', 'FL with the a priori model only (GP off)', 'none'),
        Scenario('gp', 'FL + online sparse GP (the paper\'s method, our GP)', 'sparse'),
        Scenario('gp-exact', f'FL + the paper\'s exact GP, {EXACT_CAPACITY} points: every '
                 f'{stride}th sample, spread over the run', 'exact',
                 {'learner': {'capacity': EXACT_CAPACITY, 'learn_stride': stride}}),
        Scenario('payload', f'gp, a {PAYLOAD_MASS:g} kg payload attached at the flange at '
                 f'{attach:g} s', 'sparse',
                 {'plant': {'payload_mass': PAYLOAD_MASS, 'payload_attach_time': attach}}),
        Scenario('noise', f'gp with encoder noise σ_q = {NOISE_POSITION:g} rad, '
                 f'σ_q̇ = {NOISE_VELOCITY:g} rad/s, samples over {NOISE_SAMPLE_WINDOW} transitions',
                 'sparse', {'plant': {'encoder_noise_position': NOISE_POSITION,
                                      'encoder_noise_velocity': NOISE_VELOCITY},
                            'dataset': {'sample_window': NOISE_SAMPLE_WINDOW}}),
        Scenario('realtime', 'gp on the wall clock: the plant steps at 1 kHz of real time, the '
                 'other nodes answer the newest input they have', 'sparse', mode='realtime'),
    )}


def run_scenario(scenario: Scenario, duration: float, seed: int, layout: str, out: Path,
                 last: float, ceiling_seconds: float = PINGPONG_SECONDS,
                 check_domain: bool = True) -> dict:
    """Run, record and analyse one scenario, after ``ceiling_seconds`` of ping-pong; its
    metrics (with the graph's own figures). ``check_domain``: GraphOptions.check_domain."""
    bag = out / f'{scenario.name}.mcap'
    options = GraphOptions(duration=duration, mode=scenario.mode, layout=layout, gp=scenario.gp,
                           seed=seed, record=bag, parameters=scenario.parameters,
                           run_dir=out / 'logs' / scenario.name, progress=True,
                           check_domain=check_domain)
    print(f'experiment: {scenario.name}: {scenario.description}', flush=True)
    started = time.monotonic()
    ceiling = pingpong.measure(ceiling_seconds)
    result = run_graph(options)
    if result.exit_code != 0 and result.safety_stop is None:   # a stop is a result
        raise RuntimeError(f'scenario {scenario.name} failed: {result.message}')
    run = load_run(bag)
    metrics = analyze(run, last)
    figures = write_plots(run, metrics, out / 'figures' / scenario.name)
    metrics['scenario'] = {'name': scenario.name, 'description': scenario.description,
                           'gp': scenario.gp, 'parameters': scenario.parameters, 'seed': seed,
                           'mode': scenario.mode}
    metrics['graph'] = {'layout': layout, 'finished': time.strftime('%Y-%m-%d %H:%M'),
                        'wall_s': result.wall_time, 'sim_s': result.sim_time,
                        'real_time_factor': result.real_time_factor,
                        'cpu_s_per_sim_s': {n: c / result.sim_time
                                            for n, c in result.cpu_seconds.items()},
                        'cores': os.cpu_count(),
                        'safety_stop': result.safety_stop,
                        'pingpong_round_trips_per_s': ceiling['round_trips_per_s']}
    metrics['figures'] = [str(path.relative_to(out)) for path in figures]
    metrics['graph']['scenario_wall_s'] = time.monotonic() - started   # with ceiling and analysis
    print(f'experiment: {scenario.name}: {result.message.splitlines()[0]}', flush=True)
    return metrics


class ExperimentFailed(RuntimeError):
    """A scenario failed; ``results`` holds the metrics of those that finished before it."""

    def __init__(self, message: str, results: Dict[str, dict]) -> None:
        super().__init__(message)
        self.results = results


def run_experiment(names: Sequence[str], duration: float, seed: int, layout: str, out: Path,
                   last: float, ceiling_seconds: float = PINGPONG_SECONDS) -> Dict[str, dict]:
    """Every scenario of ``names`` in order, ``metrics.json`` rewritten after each. The first
    looks for another graph on the domain before it starts; the others, which start as soon as
    the one before has stopped, rely on the graph's check during the run.

    :raises ExperimentFailed: when one fails (the later ones are not run).
    """
    out.mkdir(parents=True, exist_ok=True)
    table = scenarios(duration)
    results: Dict[str, dict] = {}
    for index, name in enumerate(names):
        try:
            results[name] = run_scenario(table[name], duration, seed, layout, out, last,
                                         ceiling_seconds, check_domain=index == 0)
        except RuntimeError as error:   # a graph run stopped by a signal ends here too
            raise ExperimentFailed(str(error), results) from error
        except KeyboardInterrupt as error:   # Ctrl-C outside a graph run (ping-pong, analysis)
            raise ExperimentFailed(f'stopped by SIGINT in scenario {name}', results) from error
        (out / 'metrics.json').write_text(json.dumps(results, indent=1))
    return results


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog='experiment', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--scenarios', nargs='+', choices=list(scenarios(1.0)),
                        default=list(scenarios(1.0)), help='default: all')
    parser.add_argument('--duration', type=float, help='sim seconds per scenario (default 20; '
                        f'quick {QUICK["duration"]:g})')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--last', type=float, help='the final window of the targets [s] '
                        f'(default 5; quick {QUICK["last"]:g})')
    parser.add_argument('--layout', default=DEFAULT_LAYOUT, choices=sorted(LAYOUTS),
                        help=f'process layout (fl_graph --layout; default {DEFAULT_LAYOUT})')
    parser.add_argument('--quick', action='store_true',
                        help='smoke version: every step of the job on short '
                        'scenarios (too short for the targets)')
    parser.add_argument('--out', type=Path, help='a new or empty directory (default '
                        'runs/<timestamp>)')
    parser.add_argument('--readme', type=Path, help='README whose generated results section '
                        'to replace with this run\'s')
    parser.add_argument('--render', type=Path, metavar='RUN_DIR', help='run nothing: write the '
                        'report (and --readme) again from RUN_DIR/metrics.json')
    args = parser.parse_args(argv)
    if args.render is not None:
        results = json.loads((args.render / 'metrics.json').read_text())
        write_report(results, args.render, args.readme)
        return 0
    duration = args.duration or (QUICK['duration'] if args.quick else 20.0)
    last = args.last or (QUICK['last'] if args.quick else 5.0)
    ceiling_seconds = QUICK['ceiling'] if args.quick else PINGPONG_SECONDS
    out = args.out or Path('runs') / time.strftime('%Y%m%d-%H%M%S')
    if out.exists() and not (out.is_dir() and not any(out.iterdir())):
        parser.error(f'--out {out} exists and is not an empty directory: a run never replaces '
                     'another run\'s bags, metrics or report; give a new directory')
    try:
        results = run_experiment(args.scenarios, duration, args.seed, args.layout, out, last,
                                 ceiling_seconds)
    except ExperimentFailed as error:
        print(f'experiment: FAILED: {error}', file=sys.stderr)
        if error.results:   # the README keeps the last complete run's results
            write_report(error.results, out, None, failure=str(error).splitlines()[0])
        return 1
    write_report(results, out, args.readme)
    return 0


def write_report(results: Dict[str, dict], out: Path, readme: Optional[Path],
                 failure: Optional[str] = None) -> None:
    """report.md in ``out`` (see :func:`fl_sim.report.report_markdown` for ``failure``); the
    results section of ``readme`` if given."""
    report = out / 'report.md'
    report.write_text(report_markdown(results, out, failure))
    if readme is not None:
        readme.write_text(replace_section(readme.read_text(), readme_section(results, out)))
        print(f'experiment: results section of {readme} updated')
    print(f'experiment: {scenarios_wall(results):.0f} s of runs; report {report}')


if __name__ == '__main__':
    sys.exit(main())
