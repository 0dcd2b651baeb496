"""MCAP recorder: writer cost per message in-process, reader cost, and the recorder process
against a 1 kHz publisher of the graph's 7 rate topics (received / published, drops, CPU).

In-process figures write pre-serialised messages whose values follow a seeded random walk (so
compression sees realistic data): a JointState of the 7-joint arm (what the plant publishes) and
a LearningSample (the largest 1 kHz message). End to end, the installed recorder executable and
tests/support/publish_graph_traffic.py run as separate processes over DDS, on a reserved
ROS_DOMAIN_ID with localhost discovery, once per executor.
"""

import itertools
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Dict, List

import numpy as np

from bench.common import print_table, summary_us, time_calls_us

ROOT = Path(__file__).resolve().parents[1]
PUBLISHER = ROOT / 'tests' / 'support' / 'publish_graph_traffic.py'
JOINTS = [f'iiwa_joint_{i}' for i in range(1, 8)]
SEED = 0


def _messages(kind: str, count: int, seed: int) -> List[bytes]:
    from rclpy.serialization import serialize_message
    from fl_msgs.msg import LearningSample
    from sensor_msgs.msg import JointState

    rng = np.random.default_rng(seed)
    walk = np.cumsum(rng.normal(scale=1e-3, size=(count, 6, 7)), axis=0)
    result = []
    for k in range(count):
        if kind == 'JointState':
            message = JointState(name=JOINTS, position=walk[k, 0], velocity=walk[k, 1],
                                 effort=walk[k, 2])
        else:
            message = LearningSample(name=JOINTS, q=walk[k, 0], qd=walk[k, 1],
                                     qdd_desired=walk[k, 2], qdd_gramian=walk[k, 3],
                                     compensation=walk[k, 4], target=walk[k, 5])
        message.header.stamp.sec, message.header.stamp.nanosec = divmod(k * 1_000_000, 10**9)
        result.append(serialize_message(message))
    return result


def writer_costs(quick: bool) -> List[dict]:
    from fl_sim.bag import BagWriter

    count = 20_000 if quick else 100_000
    rows = []
    with tempfile.TemporaryDirectory() as directory:
        for kind, type_name in (('JointState', 'sensor_msgs/msg/JointState'),
                                ('LearningSample', 'fl_msgs/msg/LearningSample')):
            payloads = _messages(kind, count, SEED)
            raw_bytes = sum(map(len, payloads))
            for compression, chunk_size in (('none', 1 << 20), ('lz4', 1 << 20),
                                            ('zstd', 1 << 18), ('zstd', 1 << 20),
                                            ('zstd', 1 << 22)):
                path = Path(directory) / f'{kind}-{compression}-{chunk_size}.mcap'
                bag = BagWriter(path, chunk_size=chunk_size, compression=compression)
                channel = bag.add_topic('/x', type_name)
                counter = itertools.count()

                def write_one():
                    k = next(counter)
                    bag.write(channel, k, payloads[k % count])

                samples = time_calls_us(write_one, repeat=count, warmup=0)
                bag.close()
                stats = summary_us(samples)
                rows.append({'message': kind, 'bytes': raw_bytes // count,
                             'compression': compression, 'chunk_KiB': chunk_size >> 10,
                             **stats, 'msgs_per_s': 1e6 / stats['mean_us'],
                             'ratio': raw_bytes / path.stat().st_size})
    print_table(f'writer, {count} messages each (mean includes chunk compression)',
                ['message', 'B', 'compression', 'chunk KiB', 'p50 µs', 'p99 µs', 'mean µs',
                 'msgs/s', 'raw/file'],
                [[r['message'], r['bytes'], r['compression'], r['chunk_KiB'], r['p50_us'],
                  r['p99_us'], r['mean_us'], r['msgs_per_s'], r['ratio']] for r in rows])
    return rows


def reader_costs(quick: bool) -> dict:
    from fl_sim.bag import BagWriter, iter_messages, read_info, read_topics

    count = 20_000 if quick else 100_000
    payloads = _messages('JointState', count, SEED + 1)
    with tempfile.TemporaryDirectory() as directory:
        path = Path(directory) / 'read.mcap'
        with BagWriter(path) as bag:
            channel = bag.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
            for k, data in enumerate(payloads):
                bag.write(channel, k, data)
        timings = {}
        for name, read in (('read_info', lambda: read_info(path)),
                           ('iter_messages (raw)', lambda: sum(1 for _ in iter_messages(path))),
                           ('read_topics (rclpy decode)', lambda: read_topics(path))):
            started = time.perf_counter()
            read()
            timings[name] = (time.perf_counter() - started) / count * 1e6
    print_table(f'reader, {count} JointState messages (zstd, 1 MiB chunks)',
                ['pass', 'µs / message'], [[name, value] for name, value in timings.items()])
    return {'messages': count, 'us_per_message': timings}


def _reserve_domain():
    """A ROS_DOMAIN_ID reserved machine-wide, as the tests reserve theirs (tests/support)."""
    sys.path.insert(0, str(ROOT / 'tests'))
    from support.domains import reserve_domain
    return reserve_domain()


def _cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def end_to_end(quick: bool) -> List[dict]:
    from fl_sim.bag import read_info
    from fl_sim.processes import NodeProcess, ros_arguments

    seconds = 3 if quick else 10
    count = seconds * 1000
    domain, lock = _reserve_domain()
    env = {**os.environ, 'ROS_DOMAIN_ID': str(domain), 'ROS_AUTOMATIC_DISCOVERY_RANGE':
           'LOCALHOST'}
    rows = []
    try:
        with tempfile.TemporaryDirectory() as directory:
            for executor in ('events', 'single'):
                output = Path(directory) / f'{executor}.mcap'
                recorder = NodeProcess('fl_sim', 'recorder', Path(directory) / f'{executor}.log',
                                       ros_arguments({'output': str(output),
                                                      'executor': executor}), env).start()
                try:
                    if not recorder.wait_for_log('writing', 30.0):
                        raise RuntimeError(f'recorder did not start:\n{recorder.log()}')
                    publisher = subprocess.Popen([sys.executable, str(PUBLISHER), str(count)],
                                                 stdout=subprocess.PIPE, text=True, env=env)
                    publisher.stdout.readline()  # "publishing": subscriptions matched
                    cpu_start, wall_start = _cpu_seconds(recorder.popen.pid), time.monotonic()
                    publisher.stdout.readline()  # "published ..."
                    publisher.wait(60.0)         # acknowledged: every message reached the recorder
                    cpu = _cpu_seconds(recorder.popen.pid) - cpu_start
                    wall = time.monotonic() - wall_start
                finally:
                    code = recorder.stop(timeout=10.0)
                info = read_info(output)
                statistics = info.recorder_statistics() or {}
                published = 7 * count
                received = sum(s.received for name, s in statistics.items()
                               if name != '/robot_description')
                rows.append({'executor': executor, 'seconds': seconds, 'published': published,
                             'received': received, 'received_ratio': received / published,
                             'dropped': sum(s.dropped for s in statistics.values()),
                             'cpu_core_fraction': cpu / wall,
                             'cpu_us_per_message': cpu / published * 1e6,
                             'exit_code': code, 'bag_MB': info.size_bytes / 1e6})
    finally:
        lock.close()
    print_table(f'recorder process vs 1 kHz publisher on 7 topics ({seconds} s, zstd, 1 MiB)',
                ['executor', 'published', 'received', 'recv/pub', 'dropped', 'CPU (cores)',
                 'CPU µs/msg', 'bag MB'],
                [[r['executor'], r['published'], r['received'], r['received_ratio'],
                  r['dropped'], r['cpu_core_fraction'], r['cpu_us_per_message'], r['bag_MB']]
                 for r in rows])
    events, single = rows
    print(f'CPU per message, single-threaded / events executor: '
          f'{single["cpu_us_per_message"] / events["cpu_us_per_message"]:.2f}')
    return rows


def run(quick: bool) -> Dict[str, object]:
    return {'writer': writer_costs(quick), 'reader': reader_costs(quick),
            'end_to_end': end_to_end(quick)}
