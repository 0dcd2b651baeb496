"""``fl_bag``: look into, replay and analyse MCAP bags of the graph.

    fl_bag info BAG [--json]
    fl_bag replay BAG [--rate F] [--topics T ...] [--no-clock] [--loop] [--wait-for-subscribers S]
    fl_bag analyze ...      (arguments are fl_sim.analysis's)

Exit status: 0 on success, 2 on a bad request or an unreadable bag (the message says which),
3 when replay's subscribers did not appear in time.
"""

import argparse
import importlib
import json
import sys
import time
from pathlib import Path
from typing import Dict, List, Optional, Sequence

from fl_sim.bag import BagError, BagInfo, TopicInfo, read_info


def _qos_summary(topic: TopicInfo) -> str:
    kinds = sorted({f'{offer.reliability} {offer.durability}' for offer in topic.offered_qos})
    return f'{" | ".join(kinds) or "-"} ({len(topic.offered_qos)} pub)'


def _rate_hz(info: BagInfo, topic: str) -> Optional[float]:
    count = info.message_counts[topic]
    if count < 2:
        return None
    span = info.last_log_time[topic] - info.first_log_time[topic]
    return (count - 1) / (span * 1e-9) if span > 0 else None


def info_document(info: BagInfo) -> Dict[str, object]:
    """Everything ``fl_bag info`` shows, as JSON-able data."""
    statistics = info.recorder_statistics()
    return {
        'path': str(info.path), 'size_bytes': info.size_bytes, 'profile': info.profile,
        'library': info.library, 'finished': info.finished, 'truncation': info.truncation,
        'readable_bytes': info.readable_bytes, 'chunks': info.chunk_count,
        'start_ns': info.start_ns, 'end_ns': info.end_ns, 'duration_s': info.duration_s,
        'messages': info.message_count,
        'dropped': None if statistics is None else sum(s.dropped for s in statistics.values()),
        'topics': {
            name: {'type': topic.type_name, 'count': info.message_counts[name],
                   'rate_hz': _rate_hz(info, name),
                   'offered_qos': _qos_summary(topic),
                   'dropped': None if statistics is None or name not in statistics
                   else statistics[name].dropped}
            for name, topic in sorted(info.topics.items())},
    }


def _wall(time_ns: Optional[int]) -> str:
    if time_ns is None:
        return '-'
    return time.strftime('%Y-%m-%d %H:%M:%S', time.localtime(time_ns * 1e-9)) + \
        f'.{time_ns % 1_000_000_000 // 1_000_000:03d}'


def _table(header: Sequence[str], rows: List[Sequence[str]]) -> str:
    widths = [max(len(str(cell)) for cell in column) for column in zip(header, *rows)]
    lines = ['  '.join(str(cell).ljust(width) for cell, width in zip(row, widths)).rstrip()
             for row in [header, *rows]]
    lines.insert(1, '  '.join('-' * width for width in widths))
    return '\n'.join(lines)


def format_info(info: BagInfo) -> str:
    """Human-readable ``fl_bag info``."""
    document = info_document(info)
    if info.finished:
        state = 'finished'
    else:
        state = (f'TRUNCATED: {info.truncation}; read {info.chunk_count} complete chunks '
                 f'({info.readable_bytes} of {info.size_bytes} bytes)')
    if document['dropped'] is None:
        drops = 'no recorder statistics (the recording did not finish)'
    else:
        drops = f'{document["dropped"]} dropped (recorder statistics)'
    lines = [
        f'path:      {info.path} ({info.size_bytes / 1e6:.3f} MB)',
        f'state:     {state}',
        f'profile:   {info.profile or "-"}   library: {info.library or "-"}',
        f'time:      {_wall(info.start_ns)} .. {_wall(info.end_ns)} '
        f'({info.duration_s:.3f} s, log time)',
        f'messages:  {info.message_count} in {info.chunk_count} chunks; {drops}',
        '',
    ]
    rows = []
    for name, topic in document['topics'].items():
        rate = '-' if topic['rate_hz'] is None else f'{topic["rate_hz"]:.1f}'
        dropped = '-' if topic['dropped'] is None else str(topic['dropped'])
        rows.append([name, topic['type'], str(topic['count']), rate, dropped,
                     topic['offered_qos']])
    lines.append(_table(['topic', 'type', 'count', 'rate Hz', 'dropped', 'offered QoS'], rows))
    return '\n'.join(lines)


def _info(arguments: argparse.Namespace) -> int:
    info = read_info(arguments.bag)
    print(json.dumps(info_document(info), indent=2) if arguments.json else format_info(info))
    return 0


def _replay(arguments: argparse.Namespace) -> int:
    from fl_sim.replay import ReplayOptions, run  # rclpy only for this command

    options = ReplayOptions(
        rate=arguments.rate, topics=tuple(arguments.topics) if arguments.topics else None,
        clock=arguments.clock, loop=arguments.loop, queue_depth=arguments.queue_depth,
        wait_for_subscribers=arguments.wait_for_subscribers)
    return run(arguments.bag, options)


def _analyze(arguments: List[str]) -> int:
    try:
        analysis = importlib.import_module('fl_sim.analysis')
    except ModuleNotFoundError as error:
        if error.name != 'fl_sim.analysis':
            raise
        raise BagError('analyze is not available: fl_sim.analysis is not installed') from error
    return analysis.main(arguments)


def parser() -> argparse.ArgumentParser:
    root = argparse.ArgumentParser(prog='fl_bag', description=__doc__.split('\n\n')[0])
    commands = root.add_subparsers(dest='command', required=True)

    info = commands.add_parser('info', help='profile, duration, topics, counts, rates, QoS, '
                                            'drops; also of truncated bags')
    info.add_argument('bag', type=Path)
    info.add_argument('--json', action='store_true', help='print JSON instead of a table')
    info.set_defaults(run=_info)

    replay = commands.add_parser('replay', help='republish the recorded messages with /clock')
    replay.add_argument('bag', type=Path)
    replay.add_argument('--rate', type=float, default=1.0, help='speed factor (default 1)')
    replay.add_argument('--topics', nargs='+', metavar='TOPIC', help='only these topics')
    replay.add_argument('--clock', action=argparse.BooleanOptionalAction, default=True,
                        help='publish /clock: the recorded one, else from header stamps')
    replay.add_argument('--loop', action='store_true', help='start over at the end')
    replay.add_argument('--queue-depth', type=int, default=1000,
                        help='KEEP_LAST depth of the publishers (default 1000)')
    replay.add_argument('--wait-for-subscribers', type=float, default=0.0, metavar='SECONDS',
                        help='first wait until every topic has a subscriber (fail after S s)')
    replay.set_defaults(run=_replay)

    analyze = commands.add_parser('analyze', add_help=False,
                                  help='tracking, estimation and learning figures of a run')
    analyze.add_argument('arguments', nargs=argparse.REMAINDER)
    return root


def main(argv: Optional[List[str]] = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ['analyze']:   # fl_sim.analysis parses its own arguments, options first or not
        command, run = 'analyze', lambda: _analyze(argv[1:])
    else:
        arguments = parser().parse_args(argv)
        command, run = arguments.command, lambda: arguments.run(arguments)
    try:
        return run()
    except (BagError, ValueError, OSError) as error:
        print(f'fl_bag {command}: error: {error}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
