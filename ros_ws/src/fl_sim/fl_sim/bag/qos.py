"""Publishers' QoS profiles in channel metadata (``offered_qos_profiles``), as rosbag2
(metadata version 9, Jazzy) serialises them."""

from dataclasses import asdict, dataclass
from typing import Iterable, List

import yaml

from .conventions import BagError

DURATION_INFINITE_NS = 2**63 - 1  # RMW_DURATION_INFINITE = {9223372036 s, 854775807 ns}
# Policies written as integers by rosbag2 < Jazzy (rmw enum values), read for older bags.
_POLICY_NAMES = {
    'history': {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'},
    'reliability': {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
                    4: 'best_available'},
    'durability': {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
                   4: 'best_available'},
    'liveliness': {0: 'system_default', 1: 'automatic', 3: 'manual_by_topic', 4: 'unknown',
                   5: 'best_available'},
}


@dataclass(frozen=True)
class OfferedQos:
    """One publisher's QoS profile; policies by their rmw names (``keep_last``, ``reliable``…)."""

    history: str = 'keep_last'
    depth: int = 10
    reliability: str = 'reliable'
    durability: str = 'volatile'
    deadline_ns: int = DURATION_INFINITE_NS
    lifespan_ns: int = DURATION_INFINITE_NS
    liveliness: str = 'automatic'
    liveliness_lease_duration_ns: int = DURATION_INFINITE_NS
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self) -> None:
        for policy, names in _POLICY_NAMES.items():
            if getattr(self, policy) not in names.values():
                raise ValueError(f'QoS {policy} {getattr(self, policy)!r} is not one of '
                                 f'{sorted(names.values())}')


_DURATIONS = ('deadline', 'lifespan', 'liveliness_lease_duration')


def qos_profiles_to_yaml(profiles: Iterable[OfferedQos]) -> str:
    """``offered_qos_profiles`` channel metadata: a YAML sequence, one mapping per publisher."""
    documents = []
    for qos in profiles:
        document = {}
        for key, value in asdict(qos).items():
            if key.endswith('_ns'):
                value = {'sec': value // 1_000_000_000, 'nsec': value % 1_000_000_000}
                key = key[:-3]
            document[key] = value
        documents.append(document)
    return yaml.safe_dump(documents, sort_keys=False, default_flow_style=False).rstrip('\n')


def qos_profiles_from_yaml(text: str) -> List[OfferedQos]:
    """Inverse of :func:`qos_profiles_to_yaml`; also reads integer policies of older rosbag2."""
    if not text.strip():
        return []
    documents = yaml.safe_load(text)
    if not isinstance(documents, list):
        raise BagError(f'offered_qos_profiles is not a YAML sequence: {text[:80]!r}')
    profiles = []
    for document in documents:
        values = {}
        for key, value in document.items():
            if key in _DURATIONS:
                values[key + '_ns'] = int(value['sec']) * 1_000_000_000 + int(value['nsec'])
            elif key in _POLICY_NAMES and isinstance(value, int):
                values[key] = _POLICY_NAMES[key].get(value, 'unknown')
            elif key in ('depth', 'avoid_ros_namespace_conventions', *_POLICY_NAMES):
                values[key] = value
        profiles.append(OfferedQos(**values))
    return profiles
