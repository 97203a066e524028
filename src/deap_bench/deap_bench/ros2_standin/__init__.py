"""A ``ros2`` command for the PyPI path, where ros2cli is not installed.

The verbs the bench's users type, with ros2cli jazzy's arguments, output and
exit status (``tests/data/ros2cli/`` holds the real CLI's transcripts they are
checked against): ``run``; ``node list/info``; ``param get/set/list/describe/
dump/load``; ``topic list/info/echo/hz/pub``; ``service list/call``;
``lifecycle nodes/get/set``. There is no daemon: each command discovers the
graph itself (:mod:`.graph`). ``scripts/env.sh`` puts it on ``PATH`` only where
no ``ros2`` is found, so it never shadows a real one.
"""
