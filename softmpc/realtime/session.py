"""The device's side of the wire protocol: sessions, and the commands it holds or refuses.

:class:`CommandInbox` takes every datagram a device receives (:meth:`CommandInbox.handle`,
no socket of its own, so tests drive it directly) and keeps the newest valid command of
the current session. The rules (docs/hardware.md):

* a hello opens a session: its session number (not 0) and its sender's address. Until the
  first command of the session the device holds what it held before, echoed as sequence 0
  ("not one of yours"), and the session's sequence numbers start from the hello's. A hello
  of another session is refused while the current one is active (a packet of it within
  :data:`SESSION_IDLE`), and takes over once it is idle; a bye ends the session at once;
* a command is taken only from the session's address with its session number, with the
  arm's number of values, newer than the last packet accepted from the session and at
  most :data:`~softmpc.realtime.protocol.MAX_JUMP` ahead of it, finite and within the
  actuator's range (``low`` ≤ u ≤ ``high``);
* everything else is refused and counted by reason (:class:`Refusals`): malformed (the
  protocol refused it; another protocol version counted apart), foreign (another session
  or address), busy (a hello while another session is active), old, jump, count, range,
  kind (a measurement sent to the device).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from softmpc.errors import ProtocolError
from softmpc.realtime.protocol import VERSION, Kind, Packet, decode, newer, within_jump

__all__ = ["SESSION_IDLE", "CommandInbox", "Refusals"]

SESSION_IDLE = 1.0
"""How long a session must have sent nothing [s] before another client's hello takes it
over (a client that ended without its bye)."""

Address = tuple[str, int]


@dataclass
class Refusals:
    """Datagrams a device refused, by reason (module docstring)."""

    malformed: int = 0
    version: int = 0
    foreign: int = 0
    busy: int = 0
    old: int = 0
    jump: int = 0
    count: int = 0
    range: int = 0
    kind: int = 0
    versions_seen: set[int] = field(default_factory=set)
    """The other protocol versions that came (for the message that says so)."""

    @property
    def total(self) -> int:
        """Every refused datagram."""
        return (
            self.malformed + self.version + self.foreign + self.busy + self.old + self.jump
            + self.count + self.range + self.kind
        )  # fmt: skip

    def as_dict(self) -> dict[str, int]:
        """The non-zero counts by reason."""
        names = ("malformed", "version", "foreign", "busy", "old", "jump", "count", "range", "kind")
        return {name: getattr(self, name) for name in names if getattr(self, name)}


class CommandInbox:
    """The session and the command a device holds (module docstring).

    Args:
        low: the lowest command the device accepts, shape (n_u,).
        high: the highest, shape (n_u,).
        command: the command held before any session (the safe command), shape (n_u,).
    """

    def __init__(self, low: np.ndarray, high: np.ndarray, command: np.ndarray) -> None:
        self.low, self.high = np.asarray(low, float), np.asarray(high, float)
        self.command = np.array(command, float)
        """The newest valid command (held from the next period boundary)."""
        self.sequence = 0
        """Its sequence number in the current session (0: from before the session)."""
        self.client: Address | None = None
        """Where the session's measurements go (None: no session)."""
        self.session = 0
        """The current session's number (0: none)."""
        self.commands = 0
        """Valid commands accepted, over all sessions."""
        self.sessions = 0
        """Sessions opened."""
        self.hellos = 0
        """Hellos of the current session not answered yet (the device answers with a sample
        before its clock starts)."""
        self.refused = Refusals()
        self._last: int | None = None
        self._active = -float("inf")

    def handle(self, data: bytes, sender: Address, now: float) -> None:
        """Take one datagram from ``sender`` at ``now`` [s] (any clock; the idle rule's)."""
        try:
            packet = decode(data)
        except ProtocolError:
            self._malformed(data)
            return
        if packet.kind == Kind.HELLO:
            self._hello(packet, sender, now)
        elif packet.kind == Kind.MEASUREMENT:
            self.refused.kind += 1
        elif not self._ours(packet, sender):
            self.refused.foreign += 1
        elif packet.kind == Kind.BYE:
            self.client, self.session, self._last = None, 0, None
            self.hellos = 0
        else:
            self._command(packet, now)

    def _malformed(self, data: bytes) -> None:
        if len(data) >= 5 and data[:4] == b"SMPC" and data[4] != VERSION:
            self.refused.version += 1
            self.refused.versions_seen.add(data[4])
        else:
            self.refused.malformed += 1

    def _ours(self, packet: Packet, sender: Address) -> bool:
        return self.client is not None and packet.session == self.session and sender == self.client

    def _hello(self, packet: Packet, sender: Address, now: float) -> None:
        if packet.session == 0 or packet.values.size:
            self.refused.malformed += 1
            return
        if self._ours(packet, sender):
            if not (self._last is None or within_jump(packet.sequence, self._last)):
                self.refused.old += 1
                return
            self._last = packet.sequence
        elif self.client is None or now - self._active > SESSION_IDLE:
            self.client, self.session, self._last = sender, packet.session, packet.sequence
            self.sequence = 0  # what is held now is not one of this session's commands
            self.sessions += 1
        else:
            self.refused.busy += 1
            return
        self._active = now
        self.hellos += 1

    def _command(self, packet: Packet, now: float) -> None:
        values = packet.values
        if values.shape != self.command.shape:
            self.refused.count += 1
        elif not newer(packet.sequence, self._last):
            self.refused.old += 1
        elif self._last is not None and not within_jump(packet.sequence, self._last):
            self.refused.jump += 1
        elif not (np.all(values >= self.low) and np.all(values <= self.high)):  # NaN fails too
            self.refused.range += 1
        else:
            self._last = packet.sequence
            self.command, self.sequence = values, packet.sequence
            self.commands += 1
            self._active = now
