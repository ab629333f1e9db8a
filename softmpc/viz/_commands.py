"""meshcat commands as the bytes its viewer decodes, and a window that keeps them.

Private to :mod:`softmpc.viz`: the replay embeds packed commands in its page, the live
viewer sends them to its server, and the scene records what Pinocchio's visualizer draws.
"""

from __future__ import annotations

from typing import Any

import umsgpack  # meshcat's msgpack packer, installed with meshcat

__all__ = ["Recorder", "pack"]


def pack(command: Any) -> bytes:
    """A meshcat command as the msgpack bytes its viewer decodes.

    Floats go in single precision: float32 resolves 0.1 m to 1e-8 m, far below a pixel,
    and halves the size of an animation.
    """
    return bytes(umsgpack.packb(command.lower(), force_float_precision="single"))


class Recorder:
    """A meshcat window that keeps the commands instead of sending them anywhere.

    Attributes:
        commands: the meshcat command objects received, in order.
    """

    def __init__(self) -> None:
        self.commands: list[Any] = []

    def send(self, command: Any) -> None:
        """Keep ``command`` (what ``meshcat.Visualizer`` calls on its window)."""
        self.commands.append(command)
