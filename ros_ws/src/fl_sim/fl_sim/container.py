"""container: several of the graph's nodes in one process, e.g. ``container plant controller``.

rmw_fastrtps delivers between the nodes of one process without crossing process boundaries,
which measured here is several times cheaper in CPU per message than between processes
(``./scripts/bench graph``); the nodes then share one thread. The graph's nodes are reactive
(fl_learning.node_runtime), so any set of them can share the process; the realtime plant's
wall-clock schedule drives the process's loop and serves the other nodes between its ticks.
Parameters reach each node by its name, as with separate processes
(``--ros-args --params-file FILE``).

Usage: container NODE [NODE ...] [--ros-args ...]   with NODE one of: plant, controller,
dataset, learner, mpc, reference, recorder (constructed in the order given; put the plant
first, it publishes the robot description the others wait for). A recorder in the container records the
other nodes' topics in-process, which spares their publishers the cost of a remote reader; it
closes its bag when the container shuts down.
"""

import importlib
import sys
from typing import Callable, Dict, Tuple

from rclpy.node import Node

from fl_learning.node_runtime import run_nodes

#: Each node's module and class, imported only when the container holds the node (importing
#: them all cost every container process ~0.5 s of CPU at start, e.g. the MPC's OSQP).
NODES: Dict[str, Tuple[str, str]] = {
    'plant': ('fl_sim.plant_node', 'PlantNode'),
    'controller': ('fl_learning.controller_node', 'ControllerNode'),
    'dataset': ('fl_learning.dataset_node', 'DatasetNode'),
    'learner': ('fl_learning.learner_node', 'LearnerNode'),
    'mpc': ('fl_mpc.mpc_node', 'MpcNode'),
    'reference': ('fl_mpc.reference_node', 'ReferenceNode'),
    'recorder': ('fl_sim.recorder_node', 'RecorderNode'),
}


def node_class(name: str) -> Callable[[], Node]:
    """The class of the node called ``name`` in :data:`NODES`."""
    module, cls = NODES[name]
    return getattr(importlib.import_module(module), cls)


def main(args=None) -> None:
    argv = sys.argv[1:] if args is None else args
    split = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    names, ros_args = argv[:split], argv[split:]
    unknown = [n for n in names if n not in NODES]
    if not names or unknown or len(set(names)) != len(names):
        sys.exit(f'usage: container NODE [NODE ...] [--ros-args ...]; NODE in {sorted(NODES)} '
                 f'(each once){f"; unknown: {unknown}" if unknown else ""}')
    sys.exit(run_nodes([node_class(n) for n in names], ['container', *ros_args]))
