"""Errors of the prediction model's data and checkpoints (all derive from :class:`GraspeError`)."""

from __future__ import annotations

import os

from graspe.errors import GraspeError


class DatasetError(GraspeError, ValueError):
    """A dataset file that is missing, malformed or inconsistent with its manifest or schema.

    Args:
        path: The offending file (a shard or the manifest).
        what: The array or field at fault (``""`` for the whole file).
        reason: What was expected and what was found.
    """

    def __init__(self, path: str | os.PathLike[str], what: str, reason: str) -> None:
        self.path = str(path)
        self.what = what
        self.reason = reason
        where = f"{self.path}: {what!s}" if what else self.path
        super().__init__(f"{where}: {reason}")


class CheckpointError(GraspeError, ValueError):
    """A checkpoint that cannot be used with this code (other schema, profile or variant).

    Args:
        path: The checkpoint file.
        reason: What does not match, and what to do about it.
    """

    def __init__(self, path: str | os.PathLike[str], reason: str) -> None:
        self.path = str(path)
        self.reason = reason
        super().__init__(f"checkpoint {self.path}: {reason}")


class TaggerError(GraspeError, ValueError):
    """A return tagger file that is missing, malformed or made for other features.

    Args:
        path: The tagger file.
        reason: What is wrong, and what to do about it.
    """

    def __init__(self, path: str | os.PathLike[str], reason: str) -> None:
        self.path = str(path)
        self.reason = reason
        super().__init__(f"return tagger {self.path}: {reason}")


class SegmenterError(GraspeError, ValueError):
    """An obstacle segmenter file that is missing, malformed or of another format, or a data set it
    cannot learn from.

    Args:
        path: The segmenter file or data set.
        reason: What is wrong, and what to do about it.
    """

    def __init__(self, path: str | os.PathLike[str], reason: str) -> None:
        self.path = str(path)
        self.reason = reason
        super().__init__(f"obstacle segmenter {self.path}: {reason}")
