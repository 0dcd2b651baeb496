"""The tests' ROS_DOMAIN_ID reservations (support.domains): exclusive, and a released domain rests
while another is free."""

from support import domains


def test_a_reserved_domain_is_exclusive_and_a_released_one_rests(monkeypatch, tmp_path):
    monkeypatch.setattr(domains, 'DOMAIN_LOCK_DIR', tmp_path)
    monkeypatch.setattr(domains, 'DOMAIN_IDS', range(1, 4))
    first, first_handle = domains.reserve_domain()
    second, second_handle = domains.reserve_domain()
    assert first != second
    domains.release_domain(first_handle)
    third, third_handle = domains.reserve_domain()
    assert third not in (first, second)   # the released one rests while another is free
    fourth, fourth_handle = domains.reserve_domain()
    assert fourth == first                # all others held: the resting one is taken
    for handle in (second_handle, third_handle, fourth_handle):
        domains.release_domain(handle)


def test_when_every_free_domain_rests_the_one_resting_longest_is_taken(monkeypatch, tmp_path):
    monkeypatch.setattr(domains, 'DOMAIN_LOCK_DIR', tmp_path)
    monkeypatch.setattr(domains, 'DOMAIN_IDS', range(1, 3))
    handles = dict(domains.reserve_domain() for _ in range(2))
    order = sorted(handles)
    for domain in order:   # released one after the other: order[0] rests longest
        domains.release_domain(handles[domain])
    taken, handle = domains.reserve_domain()
    assert taken == order[0]
    domains.release_domain(handle)
