"""Errors of the network layer: every message names the file and the problem."""

from __future__ import annotations

import os


class ModelFileError(ValueError):
    """A weight, definition, mean or category file cannot be used.

    ``str(error)`` is ``"<file>: <problem>"``.
    """

    def __init__(self, source: str | os.PathLike, problem: str):
        self.source = str(source)
        self.problem = problem
        super().__init__(f'{self.source}: {problem}')
