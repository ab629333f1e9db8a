"""Files (layer 5): arm files (TOML) in and out; runs as MCAP files, and MCAP files and ROS 2
bags read back (:mod:`softmpc.io.mcap_log`, :mod:`softmpc.io.ros_record`; they need the
``ros`` extra, which importing this package does not load)."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["is_recording"]


def is_recording(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` names an MCAP file (``.mcap``) or a ROS 2 bag (a folder)."""
    target = Path(path)
    return target.suffix.lower() == ".mcap" or target.is_dir()
