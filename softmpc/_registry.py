"""The registry the controllers, estimators and studies share: name -> entry, in
registration order, where an unknown name is a clear error naming the closest known one."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import TypeVar

from softmpc._validation import did_you_mean
from softmpc.errors import InvalidParameterError

__all__ = ["Registry"]

Entry = TypeVar("Entry")


class Registry(Mapping[str, Entry]):
    """Name -> entry, in registration order.

    Args:
        kind: what an entry is, as the error message names it (``"controller"``).
    """

    def __init__(self, kind: str) -> None:
        self._kind = kind
        self._entries: dict[str, Entry] = {}

    def _register(self, name: str, entry: Entry) -> None:
        """Add ``entry`` under ``name``; a name registered twice is a code bug."""
        if name in self._entries:
            raise RuntimeError(f"{self._kind} {name!r} is registered twice")
        self._entries[name] = entry

    def _unknown(self, name: object) -> str:
        known = list(self._entries)
        return f"{self._kind} must be one of {known}, got {name!r}{did_you_mean(name, known)}"

    def __getitem__(self, name: str) -> Entry:
        """The entry registered as ``name``.

        Raises:
            InvalidParameterError: an unknown name (the message lists the known ones and
                the closest match).
        """
        try:
            return self._entries[name]
        except KeyError:
            raise InvalidParameterError(self._unknown(name)) from None

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)
