"""The project's error base: every error that a user's input, data or environment causes derives from
:class:`SwimError`. The CLI prints such an error in one line (``--debug`` shows its traceback) and keeps
the full traceback for anything else, which is a bug.

Each part keeps its own error class (``DataFormatError``, ``CheckpointError``, ...) deriving from
``SwimError`` and from the builtin it has always been (``ValueError``, ``RuntimeError``), so callers that
catch the builtin keep working.
"""

from __future__ import annotations

import contextlib
from typing import Iterator


class SwimError(Exception):
    """A problem with the user's input, data or environment; the message names the file or field and the fix."""


class UserError(SwimError, ValueError):
    """A command-line argument or input value that cannot be used as given."""


class OutputError(SwimError, OSError):
    """An output folder or file that cannot be written: in use by another process, not a folder, the disk full.

    ``OutputError(errno, message, filename)`` keeps the system's error number; its text is ``message`` alone."""

    def __str__(self) -> str:
        return self.strerror if self.errno is not None and self.strerror else super().__str__()


class NonFiniteError(SwimError, FloatingPointError):
    """Training produced NaN or inf (metrics, losses); lower the learning rate or check the data."""


def reason(exc: BaseException) -> str:
    """A library's exception as a short clause for a message: its type and the first line of its text."""
    lines = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {lines[0][:300]}" if lines else type(exc).__name__


@contextlib.contextmanager
def library_errors(error: type[SwimError], where: object, hint: str = "") -> Iterator[None]:
    """Turn any failure of the libraries reading ``where`` (a file) into ``error`` naming it; the project's own
    errors pass unchanged. For readers whose libraries (pyarrow, PyAV, PIL, numpy) raise many exception types."""
    try:
        yield
    except SwimError:
        raise
    except Exception as exc:
        raise error(f"{where}: cannot be read ({reason(exc)}){'; ' + hint if hint else ''}") from exc
