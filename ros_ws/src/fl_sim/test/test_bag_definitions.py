"""Schema text of a bag: rosbag2's complete message definitions, parsed by an independent reader."""

import importlib
from pathlib import Path

import pytest
from ament_index_python.packages import get_package_share_directory
from mcap_ros2._dynamic import generate_dynamic

from fl_sim.bag import (DEFINITION_SEPARATOR, SCHEMA_ENCODING_IDL, SCHEMA_ENCODING_MSG,
                        DefinitionNotFound, first_field_type, has_leading_stamp,
                        message_class, message_definition, split_type_name)

GRAPH_TYPES = ['sensor_msgs/msg/JointState', 'rosgraph_msgs/msg/Clock', 'std_msgs/msg/String',
               'trajectory_msgs/msg/JointTrajectory', 'rcl_interfaces/msg/Log'] + [
    f'fl_msgs/msg/{path.stem}'
    for path in sorted(Path(get_package_share_directory('fl_msgs'), 'msg').glob('*.msg'))]


def msg_file(type_name: str) -> str:
    package, namespace, name = type_name.split('/')
    return Path(get_package_share_directory(package), namespace, name + '.msg').read_text()


def python_class(type_name: str):
    package, namespace, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.{namespace}'), name)


@pytest.mark.parametrize('name,parts', [
    ('sensor_msgs/msg/JointState', ('sensor_msgs', 'msg', 'JointState')),
    ('std_msgs/Header', ('std_msgs', 'msg', 'Header')),
    ('std_srvs/srv/Trigger', ('std_srvs', 'srv', 'Trigger'))])
def test_type_names_split_with_msg_as_the_default_namespace(name, parts):
    assert split_type_name(name) == parts


@pytest.mark.parametrize('name', ['JointState', 'sensor_msgs/msg/JointState/x', 'sensor msgs/Type',
                                  '1pkg/msg/Type', ''])
def test_a_malformed_type_name_is_refused_by_the_lookup_and_the_class_loader(name):
    with pytest.raises(ValueError, match='not a ROS message type name'):
        split_type_name(name)
    with pytest.raises(ValueError, match='not a ROS message type name'):
        message_definition(name)
    with pytest.raises(ValueError, match='not a ROS message type name'):
        message_class(name)


def test_joint_state_definition_is_laid_out_like_rosbag2():
    encoding, text = message_definition('sensor_msgs/msg/JointState')
    assert encoding == SCHEMA_ENCODING_MSG
    separator = '=' * 80
    assert DEFINITION_SEPARATOR == separator
    expected = (msg_file('sensor_msgs/msg/JointState')
                + f'\n{separator}\nMSG: std_msgs/Header\n' + msg_file('std_msgs/msg/Header')
                + f'\n{separator}\nMSG: builtin_interfaces/Time\n'
                + msg_file('builtin_interfaces/msg/Time'))
    assert text == expected


def test_dependencies_appear_once_depth_first_in_sorted_order():
    _, text = message_definition('fl_msgs/msg/AccelerationCommand')
    delimiters = [line for line in text.split('\n') if line.startswith('MSG:')]
    # Duration and Time are used directly (sorted); Header's Time is not repeated.
    assert delimiters == ['MSG: builtin_interfaces/Duration', 'MSG: builtin_interfaces/Time',
                          'MSG: std_msgs/Header']
    assert text.startswith(msg_file('fl_msgs/msg/AccelerationCommand'))


@pytest.mark.parametrize('type_name', GRAPH_TYPES)
def test_independent_parser_reads_the_same_fields(type_name):
    _, text = message_definition(type_name)
    decoders = generate_dynamic(type_name, text)
    assert type_name in decoders
    # the decoded class of a zero message lists the fields in the order of the Python class
    from rclpy.serialization import serialize_message
    decoded = decoders[type_name](serialize_message(python_class(type_name)()))
    assert list(decoded.__slots__) == list(python_class(type_name).get_fields_and_field_types())


def write_definitions(root: Path, files: dict) -> callable:
    for relative, text in files.items():
        path = root / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return lambda package: str(root / package)


def test_msg_dependency_rules(tmp_path):
    lookup = write_definitions(tmp_path, {
        'pkg/msg/Top.msg': ('# Top: comment lines name no types, e.g. other/Ignored\n'
                            'int32 LIMIT=3\n'
                            'Local[3] local   # same package, fixed array\n'
                            'other/Far[] far\n'
                            'string<=4 bounded\n'
                            'float64 x 1.5\n'),
        'pkg/msg/Local.msg': 'other/Far far\n',
        'other/msg/Far.msg': 'uint8 value\n',
    })
    encoding, text = message_definition('pkg/msg/Top', lookup)
    assert encoding == SCHEMA_ENCODING_MSG
    sections = text.split(f'\n{DEFINITION_SEPARATOR}\n')
    assert [section.split('\n', 1)[0] for section in sections[1:]] == [
        'MSG: other/Far', 'MSG: pkg/Local']
    assert sections[2] == 'MSG: pkg/Local\nother/Far far\n'


def test_idl_fallback_when_no_msg_file(tmp_path):
    lookup = write_definitions(tmp_path, {
        'pkg/msg/Top.idl': '#include "pkg/msg/Part.idl"\nmodule pkg { };\n',
        'pkg/msg/Part.idl': 'module pkg { };\n',
    })
    encoding, text = message_definition('pkg/msg/Top', lookup)
    assert encoding == SCHEMA_ENCODING_IDL
    assert text == (f'{DEFINITION_SEPARATOR}\nIDL: pkg/msg/Top\n'
                    '#include "pkg/msg/Part.idl"\nmodule pkg { };\n'
                    f'\n{DEFINITION_SEPARATOR}\nIDL: pkg/msg/Part\nmodule pkg {{ }};\n')


def test_missing_definition_and_bad_names_are_explicit(tmp_path):
    with pytest.raises(DefinitionNotFound, match='Nowhere'):
        message_definition('pkg/msg/Nowhere', write_definitions(tmp_path, {}))
    with pytest.raises(DefinitionNotFound, match='not installed'):
        message_definition('no_such_package_xyz/msg/Thing')
    with pytest.raises(ValueError, match='not a ROS message type name'):
        message_definition('JointState')


@pytest.mark.parametrize('type_name,stamped', [
    ('sensor_msgs/msg/JointState', True), ('rosgraph_msgs/msg/Clock', True),
    ('fl_msgs/msg/AccelerationCommand', True),  # constants come before the header
    ('std_msgs/msg/String', False), ('trajectory_msgs/msg/JointTrajectory', True),
    ('rcl_interfaces/msg/Log', False),  # starts with a Time, not a Header
])
def test_leading_stamp_types(type_name, stamped):
    assert has_leading_stamp(type_name, message_definition(type_name)[1]) is stamped


def test_first_field_skips_comments_constants_and_array_suffixes():
    assert first_field_type('# c\n\nuint8 A=1\nuint8 B = 2\npkg/T[4] x\n') == 'pkg/T'
    assert first_field_type(f'# only\n{DEFINITION_SEPARATOR}\nMSG: a/B\nint32 x\n') is None
