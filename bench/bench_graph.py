"""The graph at 1 kHz against its two ceilings: lockstep speed and CPU, realtime control.

* ceiling 1 — a bare rclpy ping-pong between two processes (fl_sim.pingpong), measured before
  and after the graph runs: a lockstep step of a loop split over processes needs at least one
  such round trip, so steps/s ≤ round trips/s (the loop's own process needs none);
* ceiling 2 — the in-process composition of the same modules (fl_sim.composition), no ROS, one
  thread, with the GP and its fits, without the fits (the graph runs them in a worker process),
  and with the GP off: its CPU per step bounds the real-time factor on this machine's cores even
  with messages that cost nothing;
* what one publish costs by where its readers are (bench.publish);
* the graph in lockstep, GP on, recording, the paper's task, in fl_graph's default layout for the
  full duration (20 s; quick: 3 s) and, shorter, in the other layouts: the real-time factor, its
  ratio to ceiling 1, and the CPU of every process (fit workers included) per sim second;
* the default layout with every subscription on the middleware (no intra-process delivery,
  fl_learning.intra_process), GP off, against the same with it: what that delivery saves;
* realtime, GP on and learning, recording, default layout, 20 s (quick: 5 s): the plant's wall
  time for its sim time, the steps after the first 0.5 s that applied a command answering a state
  at most 2 ms old (read from the bag: the torque the plant reports in /joint_states against the
  command answering that state, fl_sim.run_metrics), the held steps, and the tracking error of
  the last 5 s against lockstep nominal FL's (the in-process composition, the lockstep graph's
  result bit for bit) on every moving joint.

The must-show table puts each figure next to its target.
"""

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import List, Optional

import numpy as np

from bench.common import print_table
from fl_learning.node_runtime import INTRA_PROCESS
from fl_learning.settings import LearningSettings
from fl_sim import pingpong
from fl_sim.composition import Composition, run_in_process
from fl_sim.graph import DEFAULT_LAYOUT, LAYOUTS, GraphOptions, run_graph
from fl_sim.recorded_run import load_run
from fl_sim.report import cpu_per_process
from fl_sim.run_metrics import FRESH_AGE, analyze, rms

PUBLISH_CASES = ((0, 0), (1, 0), (0, 1), (2, 1))   # (readers in the process, in others)
LAST = 5.0   # [s] the window of the tracking comparison
TARGETS = {'lockstep_rtf': 1.0, 'to_pingpong': 0.5, 'cpu_s_per_sim_s': 1.5,
           'realtime_wall_per_sim': 20.2 / 20.0, 'fresh_fraction': 0.99, 'held_fraction': 0.01,
           'tracking_ratio': 0.2}


def publish_costs() -> List[dict]:
    rows = []
    for local, remote in PUBLISH_CASES:
        out = subprocess.run([sys.executable, '-m', 'bench.publish', 'measure', str(local),
                              str(remote)], check=True, capture_output=True, text=True,
                             timeout=120).stdout
        row = json.loads(out)
        if row['matched'] != local + remote:
            raise RuntimeError(f'publish bench: {row["matched"]} of {local + remote} readers matched')
        rows.append(row)
    return rows


IN_PROCESS = {'GP on': LearningSettings(), 'GP on, no fits': LearningSettings(first_fit_at=0.0),
              'GP off': LearningSettings(gp='none')}


def in_process(seconds: float, learning: LearningSettings = LearningSettings()) -> dict:
    """The composition for ``seconds`` of sim time: its RTF, and its CPU per step (one thread)."""
    started, cpu = time.perf_counter(), time.process_time()
    run_in_process(Composition(learning=learning), round(seconds * 1000))
    wall, cpu = time.perf_counter() - started, time.process_time() - cpu
    return {'sim_s': seconds, 'wall_s': wall, 'real_time_factor': seconds / wall,
            'cpu_ms_per_step': cpu / seconds, 'bound_on_cores': os.cpu_count() * seconds / cpu}


def graph(directory: Path, name: str, seconds: float, **options) -> dict:
    """One fl_graph run (recorded unless ``record=False``): its figures, and the bag's path. A
    run the plant's safety monitor stopped is a result (``safety_stop``: why, and the figures
    up to the stop); any other failure raises."""
    record = options.pop('record', True)
    bag = directory / f'{name}.mcap' if record else None
    result = run_graph(GraphOptions(duration=seconds, record=bag, run_dir=directory / name,
                                    progress=False, **options))
    if result.exit_code != 0 and result.safety_stop is None:
        raise RuntimeError(f'graph {name} failed: {result.message}')
    status = result.plant_status
    cpu = {n: c / result.sim_time for n, c in result.cpu_seconds.items()}
    return {'sim_s': result.sim_time, 'wall_s': result.wall_time,
            'real_time_factor': result.real_time_factor, 'cpu_s_per_sim_s': cpu,
            'cpu_total_s_per_sim_s': sum(cpu.values()), 'steps': status.steps,
            'deadline_misses': status.deadline_misses, 'commands_late': status.commands_late,
            'steps_held': status.steps_held, 'steps_saturated': status.steps_saturated,
            'safety_stop': result.safety_stop,
            'bag': str(bag) if bag else None}


def nominal_last_rms(seconds: float) -> np.ndarray:
    """RMS (q_d − q) of the last LAST s of lockstep nominal FL, per joint [rad] (in process: the
    lockstep graph's result bit for bit)."""
    composition = Composition(learning=LearningSettings(gp='none'))
    log = run_in_process(composition, round(seconds * 1000))
    reference = np.array([composition.reference.sample(t)[0] for t in log.t])
    last = log.t >= log.t[-1] - LAST + 1e-9
    return rms((reference - log.q)[last])


def realtime_figures(run: dict, nominal: np.ndarray) -> dict:
    """The realtime targets' figures of a recorded realtime run; after a safety stop the
    tracking target is missed whatever the RMS up to it."""
    recorded = load_run(run['bag'])
    metrics = analyze(recorded, last_seconds=LAST)
    moving = np.array(metrics['tracking']['moving'])
    tracking = np.array(metrics['tracking']['true']['last']['rms_rad'], dtype=float)
    if run['safety_stop']:
        tracking[:] = np.inf
    return {'wall_per_sim': run['wall_s'] / run['sim_s'], 'commands': metrics['commands'],
            'tracking_ratio': (tracking / nominal)[moving].tolist(),
            'worst_tracking_ratio': float(np.max((tracking / nominal)[moving]))}


def run(quick: bool) -> dict:
    seconds, layout_seconds, realtime_seconds = (3.0, 2.0, 5.0) if quick else (20.0, 5.0, 20.0)
    with tempfile.TemporaryDirectory(prefix='bench_graph_') as tmp:
        directory = Path(tmp)
        before = pingpong.measure(3.0 if quick else 10.0)
        publishing = publish_costs()
        alone = {name: in_process(layout_seconds, learning) for name, learning in IN_PROCESS.items()}
        lockstep = graph(directory, 'lockstep', seconds)
        layouts = {layout: graph(directory, f'lockstep-{layout}', layout_seconds, layout=layout)
                   for layout in LAYOUTS if layout != DEFAULT_LAYOUT}
        delivery = {}
        for on in ('0', '1'):
            os.environ[INTRA_PROCESS] = on
            delivery[on] = graph(directory, f'delivery-{on}', layout_seconds, gp='none')
        realtime = graph(directory, 'realtime', realtime_seconds, mode='realtime')
        after = pingpong.measure(3.0 if quick else 10.0)
        nominal = nominal_last_rms(realtime_seconds)
        figures = realtime_figures(realtime, nominal)
    ceiling = min(before['round_trips_per_s'], after['round_trips_per_s'])
    to_pingpong = 1000.0 * lockstep['real_time_factor'] / ceiling
    print_table('ceilings', ['what', 'figure'],
                [['bare rclpy ping-pong before / after the graph, round trips/s',
                  f"{before['round_trips_per_s']:.0f} / {after['round_trips_per_s']:.0f}"]]
                + [[f'in-process composition, {name}: RTF (CPU ms per step; RTF bound on '
                    f'{os.cpu_count()} cores)',
                    f"{r['real_time_factor']:.2f} ({r['cpu_ms_per_step']:.2f}; "
                    f"{r['bound_on_cores']:.2f})"] for name, r in alone.items()])
    no_reader = publishing[0]['p50_us']
    print_table('one publish (7-joint JointState, loop QoS) by where its readers are',
                ['readers in the process', 'in other processes', 'p50 [µs]', 'p99 [µs]',
                 'x no reader (p50)'],
                [[r['local_readers'], r['remote_readers'], r['p50_us'], r['p99_us'],
                  r['p50_us'] / no_reader] for r in publishing])
    print_table(f'lockstep, GP on, recording: {DEFAULT_LAYOUT} {seconds:g} s, the other layouts '
                f'{layout_seconds:g} s',
                ['layout', 'RTF', 'x ping-pong', 'CPU s / sim s (all)', 'per process'],
                [[layout, r['real_time_factor'], 1000.0 * r['real_time_factor'] / ceiling,
                  r['cpu_total_s_per_sim_s'], cpu_per_process(r['cpu_s_per_sim_s'])]
                 for layout, r in {DEFAULT_LAYOUT: lockstep, **layouts}.items()])
    print_table(f'intra-process delivery, {DEFAULT_LAYOUT}, GP off, {layout_seconds:g} s',
                ['subscriptions in the process', 'RTF', 'CPU s / sim s (all)', 'per process'],
                [[{'0': 'on the middleware', '1': 'from their publishers'}[on],
                  r['real_time_factor'], r['cpu_total_s_per_sim_s'],
                  cpu_per_process(r['cpu_s_per_sim_s'])] for on, r in delivery.items()])
    commands = figures['commands']
    print_table(f'realtime, GP on, recording, {DEFAULT_LAYOUT}, {realtime_seconds:g} s',
                ['figure', 'value'],
                [['wall s per sim s', figures['wall_per_sim']],
                 ['steps applying a command answering a state <= 2 ms old (after 0.5 s)',
                  percent(commands['fresh_fraction'])],
                 ['steps held', percent(commands['held_fraction'])],
                 ['command age p50 / p99 / max [ms]',
                  ' / '.join('-' if commands['age_ms'][key] is None else
                             f"{commands['age_ms'][key]:.0f}" for key in ('p50', 'p99', 'max'))],
                 ['sim s run (safety stop: why)',
                  f"{realtime['sim_s']:.3f}" + (f" ({realtime['safety_stop']})"
                                                 if realtime['safety_stop'] else '')],
                 ['deadline misses', realtime['deadline_misses']],
                 ['saturated steps', realtime['steps_saturated']],
                 [f'tracking RMS last {LAST:g} s / lockstep nominal FL, per moving joint',
                  ', '.join(f'{100 * r:.1f} %' for r in figures['tracking_ratio'])],
                 ['CPU s / sim s (all)', realtime['cpu_total_s_per_sim_s']]])
    must = must_show(lockstep, to_pingpong, ceiling, realtime, figures, seconds, realtime_seconds)
    print_table('must show (issue: the 1 kHz loop at real-time speed)',
                ['target', 'goal', 'measured', ''], must)
    return {'pingpong': {'before': before, 'after': after, 'ceiling': ceiling},
            'publish': publishing, 'in_process': alone, 'lockstep': lockstep,
            'to_pingpong': to_pingpong, 'layouts': layouts, 'intra_process': delivery,
            'realtime': {**realtime, **figures, 'nominal_last_rms_rad': nominal.tolist()},
            'must_show': must, 'cpu_count': os.cpu_count()}


def percent(fraction: Optional[float]) -> str:
    """A fraction as a percentage; '-' for none (a run stopped before it had steps to count)."""
    return '-' if fraction is None else f'{100 * fraction:.2f} %'


def must_show(lockstep: dict, to_pingpong: float, ceiling: float, realtime: dict,
              figures: dict, seconds: float, realtime_seconds: float) -> List[List[str]]:
    """[target, goal, measured, met] rows."""
    commands = figures['commands']
    rows = [
        (f'lockstep RTF, {DEFAULT_LAYOUT}, GP on, recording, {seconds:g} s', '>= 1.0',
         f"{lockstep['real_time_factor']:.2f}", lockstep['real_time_factor'] >= TARGETS['lockstep_rtf']),
        ('... against the ping-pong ceiling of the same run', '>= 0.5 x',
         f'{to_pingpong:.2f} x ({ceiling:.0f} round trips/s)', to_pingpong >= TARGETS['to_pingpong']),
        ('whole-graph CPU (every process, fit workers included)', '<= 1.5 CPU s / sim s',
         f"{lockstep['cpu_total_s_per_sim_s']:.2f}",
         lockstep['cpu_total_s_per_sim_s'] <= TARGETS['cpu_s_per_sim_s']),
        (f'realtime wall time for {realtime_seconds:g} s of sim', f'<= {20.2 * realtime_seconds / 20:g} s',
         f"{realtime['wall_s']:.2f} s", figures['wall_per_sim'] <= TARGETS['realtime_wall_per_sim']),
        (f'realtime steps applying a command answering a state <= {FRESH_AGE * 1e3:g} ms old',
         '>= 99 %', percent(commands['fresh_fraction']),
         (commands['fresh_fraction'] or 0.0) >= TARGETS['fresh_fraction']),
        ('realtime steps held', '<= 1 %', percent(commands['held_fraction']),
         commands['held_fraction'] is not None
         and commands['held_fraction'] <= TARGETS['held_fraction']),
        (f'realtime tracking RMS last {LAST:g} s / lockstep nominal FL, worst moving joint',
         '<= 20 %', (f"{100 * figures['worst_tracking_ratio']:.1f} %"
                     if not realtime['safety_stop'] else realtime['safety_stop']),
         figures['worst_tracking_ratio'] <= TARGETS['tracking_ratio']),
    ]
    return [[target, goal, measured, 'met' if met else '**missed**']
            for target, goal, measured, met in rows]
