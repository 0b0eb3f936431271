"""``python -m fluid_ros.nodes EXE [--ros-args ...]``: run a node without console scripts."""

import sys

from fluid_ros import graph

if __name__ == '__main__':
    if len(sys.argv) < 2 or sys.argv[1] not in graph.EXECUTABLES:
        names = ','.join(graph.EXECUTABLES)
        print(f'usage: python -m fluid_ros.nodes {{{names}}} [--ros-args ...]', file=sys.stderr)
        raise SystemExit(2)
    exe = sys.argv.pop(1)
    raise SystemExit(graph.entry_point(exe)())
