"""``fl_bag info``: finished and truncated bags, JSON output, recorder statistics, bad input."""

import json

from fl_sim.bag import (RECORDER_STATISTICS, BagWriter, OfferedQos, TopicStatistics,
                        statistics_metadata)
from fl_sim.bag_cli import main

T0 = 1_700_000_000_000_000_000


def write_recording(path, count=500, finish=True):
    """/a at 1 kHz and /b at 100 Hz of log time, small chunks; statistics record if finished."""
    bag = BagWriter(path, chunk_size=4096, compression='lz4')
    a = bag.add_topic('/a', 'std_msgs/msg/String', [OfferedQos()])
    b = bag.add_topic('/b', 'std_msgs/msg/String',
                      [OfferedQos(reliability='best_effort', durability='transient_local')])
    for k in range(count):
        bag.write(a, T0 + k * 1_000_000, b'\x00\x01\x00\x00\x02\x00\x00\x00a\x00')
        if k % 10 == 0:
            bag.write(b, T0 + k * 1_000_000 + 1, b'\x00\x01\x00\x00\x02\x00\x00\x00b\x00')
    if finish:
        bag.add_metadata(RECORDER_STATISTICS, statistics_metadata(
            {'/a': TopicStatistics(received=count + 3, sequence_gaps=3),
             '/b': TopicStatistics(received=count // 10, message_lost=1)}))
        bag.close()
    else:
        bag.flush()  # chunks on disk, no summary, no footer: as after SIGKILL
    return path


def test_info_of_a_finished_recording(tmp_path, capsys):
    path = write_recording(tmp_path / 'run.mcap')
    assert main(['info', str(path)]) == 0
    text = capsys.readouterr().out
    assert 'state:     finished' in text
    assert '550 in' in text and '4 dropped (recorder statistics)' in text
    rows = {line.split()[0]: line.split() for line in text.splitlines() if line.startswith('/')}
    assert rows['/a'][1:5] == ['std_msgs/msg/String', '500', '1000.0', '3']
    assert rows['/b'][1:5] == ['std_msgs/msg/String', '50', '100.0', '1']
    assert 'best_effort transient_local (1 pub)' in text


def test_info_json_of_a_truncated_recording(tmp_path, capsys):
    path = write_recording(tmp_path / 'killed.mcap', finish=False)
    assert main(['info', '--json', str(path)]) == 0
    document = json.loads(capsys.readouterr().out)
    assert not document['finished'] and 'without a footer' in document['truncation']
    assert document['messages'] == 550 and document['dropped'] is None
    assert document['topics']['/a']['count'] == 500
    assert main(['info', str(path)]) == 0
    text = capsys.readouterr().out
    assert 'TRUNCATED' in text and 'no recorder statistics' in text


def test_unreadable_bag_is_reported(tmp_path, capsys):
    assert main(['info', str(tmp_path / 'missing.mcap')]) == 2
    assert 'missing.mcap' in capsys.readouterr().err
