"""Errors of `owmm convert`, one class per thing that can be wrong with its input.

All derive from `OwmmError`, so the command line prints the message as one line on
stderr and exits 2. Every message names the file (or option) at fault.
"""

from __future__ import annotations

from pathlib import Path

from owmm_logs.errors import NotARegularFileError, OwmmError
from owmm_logs.input_files import read_regular


class ConvertError(OwmmError):
    """Base of the converter's errors."""


class BagError(ConvertError):
    """An input cannot be read as a rosbag: missing, empty, not a bag, or corrupt."""

    def __init__(self, path: object, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class NothingToConvertError(ConvertError):
    """The recording has no camera stream (or no frame to make a step of)."""


class UnsupportedImageError(ConvertError):
    """An image topic carries an encoding or format the converter does not decode."""


class TopicMapError(ConvertError):
    """A `--map` TOML file or `--profile` name is malformed or unknown."""


class ScheduleError(ConvertError):
    """A `--steps` / `--scene-frames` spec or its times file is malformed."""


class LabelsError(ConvertError):
    """A `--labels` file is malformed or does not fit the converted steps."""


class StrictError(ConvertError):
    """`--strict`: the conversion had warnings (missing topics, tolerance violations)."""


def read_user_text(path: Path, what: str, error: type[ConvertError]) -> str:
    """The UTF-8 text of a file the user named (`what`: "labels file", …), or `error`
    with one line naming it."""
    try:
        return read_regular(path, f"a {what}").decode("utf-8")
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except NotARegularFileError as e:
        raise error(str(e)) from None
    except (OSError, UnicodeDecodeError) as e:
        raise error(f"{path}: unreadable {what} ({type(e).__name__})") from None
