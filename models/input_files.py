"""Reading a user's input file safely: a regular file (not a FIFO that would block, not a
folder), of a sane size, as UTF-8 text; every failure one `ModelFileError` naming the
file and what it is instead."""

from __future__ import annotations

from pathlib import Path

from pegbot.models.exceptions import ModelFileError

# the largest input pegbot reads as text (robot.toml, a calibration, a scenario, a plan: a
# plan of the slowest insertion is under 1 MB)
MAX_INPUT_BYTES = 64 * 1024 * 1024


def read_input_text(path: Path | str) -> str:
    """The text of the file at `path`; ModelFileError when it is not a readable regular
    file of UTF-8 text up to MAX_INPUT_BYTES."""
    path = Path(path)
    try:
        if not path.exists():
            raise ModelFileError(path, "cannot read: No such file or directory")
        if path.is_dir():
            raise ModelFileError(path, "cannot read: Is a directory")
        if not path.is_file():
            raise ModelFileError(path, "cannot read: not a regular file (a pipe or a device?)")
        size = path.stat().st_size
        if size > MAX_INPUT_BYTES:
            raise ModelFileError(
                path, f"cannot read: {size} bytes, more than any pegbot file ({MAX_INPUT_BYTES})"
            )
        data = path.read_bytes()
    except OSError as e:
        raise ModelFileError(path, f"cannot read: {e.strerror or e}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ModelFileError(
            path, f"not UTF-8 text (byte {e.start} is 0x{data[e.start]:02x}): not this kind of file"
        ) from None
