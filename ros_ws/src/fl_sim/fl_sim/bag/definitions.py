"""Complete message definitions (schema data), assembled like rosbag2_cpp's
LocalMessageDefinitionSource from the installed ``.msg`` / ``.idl`` files."""

import re
from pathlib import Path
from typing import Callable, List, Optional, Tuple

from .conventions import SCHEMA_ENCODING_IDL, SCHEMA_ENCODING_MSG

DEFINITION_SEPARATOR = '=' * 80
# Field types at the start of a .msg line ("pkg/Type" of "pkg/Type[] name"); byte semantics.
_MSG_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+', re.ASCII)
_IDL_INCLUDE = re.compile(r'(?:^|\n)#include\s+(?:"|<)([a-zA-Z0-9_/]+)\.idl(?:"|>)', re.ASCII)
_MSG_PRIMITIVES = frozenset({'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8',
                             'int16', 'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string'})
_ROS_NAME = '[a-zA-Z][a-zA-Z0-9_]*'
_TYPE_NAME = re.compile(rf'^({_ROS_NAME})/(?:({_ROS_NAME})/)?({_ROS_NAME})$')
_MAX_DEFINITION_DEPTH = 50
_DEFINITION_PREFIX = {SCHEMA_ENCODING_MSG: 'MSG', SCHEMA_ENCODING_IDL: 'IDL'}
_DEFINITION_EXTENSION = {SCHEMA_ENCODING_MSG: '.msg', SCHEMA_ENCODING_IDL: '.idl'}


class DefinitionNotFound(LookupError):
    """No installed definition file for a message type (in the requested format)."""


def _package_share_directory(package: str) -> str:
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    try:
        return get_package_share_directory(package)
    except PackageNotFoundError as error:
        raise DefinitionNotFound(f'package {package!r} is not installed') from error


def split_type_name(type_name: str) -> Tuple[str, str, str]:
    """``(package, namespace, Type)`` of ``pkg/ns/Type``, or of ``pkg/Type`` (namespace ``msg``);
    ValueError if it is not a ROS type name."""
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise ValueError(f'not a ROS message type name: {type_name!r} (expected pkg/msg/Type)')
    package, namespace, name = match.groups()
    return package, namespace or 'msg', name


def _definition_path(type_name: str, encoding: str,
                     share_directory: Callable[[str], str]) -> Path:
    """``<share of pkg>/<ns>/<Type>.msg|.idl`` for ``pkg/Type`` (ns = msg) or ``pkg/ns/Type``."""
    package, namespace, name = split_type_name(type_name)
    return (Path(share_directory(package)) / namespace
            / (name + _DEFINITION_EXTENSION[encoding]))


def _dependencies(text: str, package: str, encoding: str) -> List[str]:
    """Types a definition refers to, sorted (rosbag2 keeps them in a std::set)."""
    if encoding == SCHEMA_ENCODING_IDL:
        return sorted(set(_IDL_INCLUDE.findall(text)))
    found = set()
    for type_name in _MSG_FIELD_TYPE.findall(text):
        if type_name in _MSG_PRIMITIVES:
            continue
        found.add(type_name if '/' in type_name else f'{package}/{type_name}')
    return sorted(found)


def definition_delimiter(type_name: str, encoding: str = SCHEMA_ENCODING_MSG) -> str:
    """The two lines preceding each dependency: 80 ``=`` then ``MSG: pkg/Type``."""
    return f'{DEFINITION_SEPARATOR}\n{_DEFINITION_PREFIX[encoding]}: {type_name}\n'


def _complete_definition(type_name: str, encoding: str,
                         share_directory: Callable[[str], str]) -> str:
    seen = set()

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise ValueError(f'definition of {type_name} nests deeper than {_MAX_DEFINITION_DEPTH}')
        path = _definition_path(name, encoding, share_directory)
        if not path.is_file():
            raise DefinitionNotFound(f'no {path.suffix} definition of {name} (looked for {path})')
        text = path.read_bytes().decode('utf-8')
        parts = [text]
        for dependency in _dependencies(text, name.split('/')[0], encoding):
            if dependency not in seen:
                seen.add(dependency)
                parts += ['\n', definition_delimiter(dependency, encoding),
                          append(dependency, depth - 1)]
        return ''.join(parts)

    text = append(type_name, _MAX_DEFINITION_DEPTH)
    if encoding == SCHEMA_ENCODING_IDL:
        return definition_delimiter(type_name, encoding) + text
    return text


def message_definition(type_name: str, share_directory: Callable[[str], str] = None
                       ) -> Tuple[str, str]:
    """Complete definition of ``type_name`` as rosbag2 stores it: ``(encoding, text)``.

    ``ros2msg``: the type's ``.msg`` file verbatim, then for each type it uses (recursively,
    depth first, each once, in sorted order per level) a newline, a line of 80 ``=``, a line
    ``MSG: pkg/Type`` and that type's ``.msg`` text. Files come from ``share/<pkg>/msg/`` of each
    package (ament index). Without a ``.msg`` file anywhere in the tree, the same in ``ros2idl``
    (``IDL:`` delimiters, the top-level type delimited too).

    Raises DefinitionNotFound if neither format is installed.
    """
    lookup = share_directory or _package_share_directory
    try:
        return SCHEMA_ENCODING_MSG, _complete_definition(type_name, SCHEMA_ENCODING_MSG, lookup)
    except DefinitionNotFound:
        return SCHEMA_ENCODING_IDL, _complete_definition(type_name, SCHEMA_ENCODING_IDL, lookup)


def first_field_type(msg_text: str) -> Optional[str]:
    """Type of the first field (not constant) of a ``.msg`` text, or of its top-level part."""
    for line in msg_text.split('\n'):
        if line.startswith(DEFINITION_SEPARATOR):
            break
        words = line.split('#', 1)[0].split(None, 1)
        if len(words) < 2:
            continue
        type_name, rest = words
        if '=' not in rest:  # "type NAME=value" declares a constant
            return re.sub(r'\[[^\]]*\]$', '', type_name)
    return None


def has_leading_stamp(type_name: str, definition: str) -> bool:
    """Whether messages of the type start with a time stamp: a ``std_msgs/Header``, or Clock."""
    if type_name == 'rosgraph_msgs/msg/Clock':
        return True
    return first_field_type(definition) in ('std_msgs/Header', 'std_msgs/msg/Header')
