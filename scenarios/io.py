"""Atomic result files and progress bars shared by the commands."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any

from graspe.atomic import write_bytes_atomic

__all__ = ["progress", "write_bytes_atomic", "write_json_atomic"]


def write_json_atomic(path: str | os.PathLike[str], obj: Any) -> Path:
    """Write ``obj`` as indented JSON, atomically."""
    return write_bytes_atomic(path, (json.dumps(obj, indent=2) + "\n").encode())


def progress(total: float, desc: str, enabled: bool = True, unit: str = "it") -> Any:
    """A tqdm bar on stderr (stdout stays clean for JSON)."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, disable=not enabled, file=sys.stderr)


def sim_progress(total_s: float, desc: str, enabled: bool = True) -> Any:
    """A tqdm bar counting simulated seconds."""
    from tqdm import tqdm

    return tqdm(total=total_s, desc=desc, unit="sim s", disable=not enabled, file=sys.stderr,
                bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}]")
