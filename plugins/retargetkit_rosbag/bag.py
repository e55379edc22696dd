"""One ROS 2 bag (MCAP storage) being written: to a hidden temporary name, moved into place when finished."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from retargetkit.errors import RetargetkitError

from .messages import MSGDEFS


def partial_path(path: Path) -> Path:
    """Where the bag ``path`` is written until it is finished: ``.<name>.partial`` next to it."""
    return path.with_name(f".{path.name}.partial")


class BagFile:
    """An MCAP file with the ``ros2`` profile (rosbag2's MCAP storage), CDR messages, ``ros2msg`` schemas.

    Messages go to :func:`partial_path`; :meth:`finish` writes the MCAP summary and moves the file to
    ``path``; :meth:`discard` removes it.
    """

    def __init__(self, path: Path):
        from mcap_ros2.writer import Writer

        self.path = path
        self.partial = partial_path(path)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.partial, "wb")
        except OSError as e:
            raise RetargetkitError(f"{path}: cannot write the bag: {e.strerror or e}") from None
        self._writer = Writer(self._file)
        self._schemas: dict[str, Any] = {}
        self._sequence: dict[str, int] = {}
        self.messages = 0
        self._closed = False

    def write(self, topic: str, datatype: str, message: dict[str, Any], ns: int) -> None:
        """``message`` of type ``datatype`` on ``topic``, logged and published at ``ns`` nanoseconds."""
        schema = self._schemas.get(datatype)
        if schema is None:
            schema = self._schemas[datatype] = self._writer.register_msgdef(datatype, MSGDEFS[datatype])
        seq = self._sequence.get(topic, 0)
        self._sequence[topic] = seq + 1
        self._writer.write_message(topic, schema, message, log_time=ns, publish_time=ns, sequence=seq)
        self.messages += 1

    def end(self) -> None:
        """Write the MCAP summary and close the file (still at its temporary name)."""
        if not self._closed:
            self._closed = True
            try:
                self._writer.finish()
            finally:
                self._file.close()

    def finish(self) -> Path:
        """End the file and move it into place; returns where it is."""
        self.end()
        os.replace(self.partial, self.path)
        return self.path

    def discard(self) -> None:
        """Close and remove the unfinished file."""
        if not self._closed:
            self._closed = True
            self._file.close()
        self.partial.unlink(missing_ok=True)
