"""The full graph's lockstep real-time factor against its two ceilings, and realtime deadlines.

* ceiling 1 — a bare rclpy ping-pong between two processes (fl_sim.pingpong): a lockstep step
  needs at least one such round trip (state → controller → torque), so steps/s ≤ round trips/s;
* ceiling 2 — the in-process composition of the same modules (fl_sim.composition), no ROS, one
  thread; also without hyperparameter fits (the graph runs them in a worker process) and with
  the GP off (the plant, FL law, MPC and dataset alone). Its CPU per step bounds the real-time
  factor on this machine's cores even with messages that cost nothing;
* what one publish costs by where its readers are (bench.publish): the loop's largest single
  cost; in the grouped layout each of the loop process's messages has a reader, the recorder,
  in the other process;
* the graph, GP on and recording, in each process layout (fl_sim.graph.LAYOUTS), with the CPU
  each process used per sim second (where the time goes);
* realtime mode at 1 kHz for 20 s (quick: 5 s), not recorded, in each layout with the plant in a
  process of its own: the plant's deadline-miss and late-command rates, and how many steps it
  held because no command answered a state at most ``max_command_age`` old.
"""

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import List

from bench.common import print_table
from fl_learning.settings import LearningSettings
from fl_sim import pingpong
from fl_sim.composition import Composition, run_in_process
from fl_sim.graph import LAYOUTS, GraphOptions, plant_alone, run_graph
from fl_sim.report import cpu_per_process


PUBLISH_CASES = ((0, 0), (1, 0), (0, 1), (2, 1))   # (readers in the process, in others)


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


def graph(directory: Path, seconds: float, mode: str = 'lockstep', layout: str = 'separate',
          record: bool = True) -> dict:
    name = f'{mode}-{layout}'
    result = run_graph(GraphOptions(duration=seconds, mode=mode, layout=layout,
                                    record=directory / f'{name}.mcap' if record else None,
                                    run_dir=directory / name, progress=False))
    if result.exit_code != 0:
        raise RuntimeError(f'graph {name} failed: {result.message}')
    status = result.plant_status
    return {'sim_s': result.sim_time, 'wall_s': result.wall_time,
            'real_time_factor': result.real_time_factor,
            'cpu_s_per_sim_s': {n: c / result.sim_time for n, c in result.cpu_seconds.items()},
            'steps': status.steps, 'deadline_misses': status.deadline_misses,
            'commands_late': status.commands_late, 'steps_held': status.steps_held,
            'steps_saturated': status.steps_saturated}


def run(quick: bool) -> dict:
    seconds, realtime_seconds = (2.0, 5.0) if quick else (5.0, 20.0)
    with tempfile.TemporaryDirectory(prefix='bench_graph_') as tmp:
        directory = Path(tmp)
        ceiling = pingpong.measure(3.0 if quick else 10.0)
        publishing = publish_costs()
        alone = {name: in_process(seconds, learning) for name, learning in IN_PROCESS.items()}
        composed = alone['GP on']
        layouts = {layout: graph(directory, seconds, layout=layout) for layout in LAYOUTS}
        # Not recorded: on 2 cores the recorder of a realtime run falls behind, and its backlog
        # would be the measurement (tests/test_graph.py checks that drops are counted).
        realtime = {layout: graph(directory, realtime_seconds, mode='realtime', layout=layout,
                                  record=False) for layout in LAYOUTS if plant_alone(layout)}
    steps_per_s = {layout: 1000.0 * r['real_time_factor'] for layout, r in layouts.items()}
    print_table('lockstep graph, GP on, recording (1 kHz plant)',
                ['layout', 'RTF', 'steps/s', 'x ping-pong', 'x in-process', 'CPU s / sim s'],
                [[layout, r['real_time_factor'], steps_per_s[layout],
                  steps_per_s[layout] / ceiling['round_trips_per_s'],
                  r['real_time_factor'] / composed['real_time_factor'],
                  cpu_per_process(r['cpu_s_per_sim_s'])]
                 for layout, r in layouts.items()])
    print_table('ceilings', ['what', 'figure'],
                [['bare rclpy ping-pong, round trips/s', ceiling['round_trips_per_s']],
                 ['in-process composition, RTF', composed['real_time_factor']]])
    print_table(f'the modules alone (in-process composition, one thread, {seconds:g} s)',
                ['learning', 'RTF', 'CPU ms per step', f'RTF bound on {os.cpu_count()} cores'],
                [[name, r['real_time_factor'], r['cpu_ms_per_step'], r['bound_on_cores']]
                 for name, r in alone.items()])
    no_reader = publishing[0]['p50_us']
    print_table('one publish (7-joint JointState, loop QoS) by where its readers are',
                ['readers in the process', 'in other processes', 'p50 [µs]', 'p99 [µs]',
                 'x no reader (p50)'],
                [[r['local_readers'], r['remote_readers'], r['p50_us'], r['p99_us'],
                  r['p50_us'] / no_reader] for r in publishing])
    for r in realtime.values():
        r['deadline_miss_rate'] = r['deadline_misses'] / max(r['steps'], 1)
        r['late_rate'] = r['commands_late'] / max(r['steps'], 1)
        r['held_rate'] = r['steps_held'] / max(r['steps'], 1)
    print_table(f'realtime, 1 kHz, {realtime_seconds:g} s (target: deadline misses <= 1 %)',
                ['layout', 'deadline misses', 'late commands', 'held (no fresh enough command)',
                 'RTF', 'CPU s / sim s'],
                [[layout, f"{100 * r['deadline_miss_rate']:.1f} %", f"{100 * r['late_rate']:.1f} %",
                  f"{100 * r['held_rate']:.1f} %",
                  r['real_time_factor'],
                  cpu_per_process(r['cpu_s_per_sim_s'])]
                 for layout, r in realtime.items()])
    return {'pingpong': ceiling, 'publish': publishing, 'in_process': alone, 'lockstep': layouts,
            'ratios': {layout: {'to_pingpong': steps_per_s[layout] / ceiling['round_trips_per_s'],
                                'to_in_process': layouts[layout]['real_time_factor']
                                / composed['real_time_factor']} for layout in layouts},
            'realtime': realtime,
            'cpu_count': os.cpu_count()}
