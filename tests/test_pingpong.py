"""The ping-pong ceiling (fl_sim.pingpong): two real processes over DDS."""

import pytest
import rclpy

from fl_sim import pingpong


def test_the_ping_pong_counts_round_trips_between_two_processes():
    result = pingpong.measure(1.0)
    assert result['seconds'] == pytest.approx(1.0, abs=0.1)
    assert result['round_trips_per_s'] == pytest.approx(result['round_trips'] / result['seconds'])
    # A round trip costs about a millisecond on a loaded 2-core host, tens of µs on a fast one.
    assert 50 <= result['round_trips'] <= 100_000


def test_a_ping_without_an_echo_says_so_instead_of_waiting_forever(monkeypatch):
    monkeypatch.setattr(pingpong, 'DISCOVERY_TIMEOUT', 0.5)
    rclpy.init()
    try:
        with pytest.raises(RuntimeError, match='the echo was not discovered within 0.5 s'):
            pingpong.ping(0.1)
    finally:
        rclpy.try_shutdown()
