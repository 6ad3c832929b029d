"""Error classes, one family per layer.

Every error a user can cause derives from `OwmmError`; the command line prints its
message as one line on stderr and exits with `exit_code` (2: bad input), never with a
traceback. Messages name the file or thing at fault and never carry secrets.
"""

from __future__ import annotations


class OwmmError(Exception):
    """Base of all owmm errors a user can cause."""

    exit_code = 2


# --- the log layer -----------------------------------------------------------
class LogError(OwmmError):
    """A log file cannot be read as an owmm episode log."""

    def __init__(self, path: object, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class LogNotFoundError(LogError):
    pass


class NotAnMcapError(LogError):
    pass


class NotRos2ProfileError(LogError):
    pass


class TruncatedLogError(LogError):
    """The file ends early (no footer / summary): `owmm recover` can salvage it."""


class CorruptLogError(LogError):
    pass


class StepIndexError(OwmmError, IndexError):
    pass


class WriterError(OwmmError):
    """The writer was used against the contract (steps out of order, time going back…)."""


# --- the message layer ---------------------------------------------------------
class CdrError(OwmmError, ValueError):
    """CDR bytes end early, or hold more than their type: `problem` says which, `offset`
    is the reader's position in the message when it found out."""

    def __init__(self, problem: str, offset: int) -> None:
        self.problem = problem
        self.offset = offset
        super().__init__(problem)

    def __reduce__(self) -> tuple[type, tuple[str, int]]:
        return type(self), (self.problem, self.offset)


class MessageDecodeError(OwmmError, ValueError):
    """A message's bytes are not a valid CDR message of `typename`; `problem` says why."""

    def __init__(self, typename: str, problem: str) -> None:
        self.typename = typename
        self.problem = problem
        super().__init__(f"{typename}: {problem}")

    def __reduce__(self) -> tuple[type, tuple[str, str]]:
        return type(self), (self.typename, self.problem)


# --- the model layer ---------------------------------------------------------
class ModelError(OwmmError):
    """A model backend failed to answer (after its retries)."""


class ModelSpecError(OwmmError):
    """A model spec string (`oracle`, `openai:…`, `hf:…`, `cassette:…`) is malformed."""


class CassetteMissError(ModelError):
    """A replay-only cassette has no answer for a request key."""


# --- outputs -----------------------------------------------------------------
class OutputExistsError(OwmmError):
    """An output would replace an input, or an existing file without `overwrite`."""


class FolderLockedError(OwmmError):
    """Another live process holds the output folder's lock."""


class NotARegularFileError(OwmmError):
    """A path that must be a regular file is a FIFO, a device, a socket, a folder or a
    link loop (a FIFO would block its reader for ever)."""

    def __init__(self, path: object, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")
