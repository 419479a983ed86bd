"""Files written so that nothing is lost: a reader (or a killed run) never sees half a file; and
JSON documents read with one clear error.

Every result file, weights file and checkpoint goes through :func:`atomic_write`: write to a
temporary file beside the target, flush and fsync, then ``os.replace`` it over the target (atomic on
POSIX), so a kill during the write leaves the previous version intact.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any, BinaryIO, Callable

from stablegrasp.errors import UserError


def atomic_write(path: Path, write: Callable[[BinaryIO], object]) -> None:
    """Call ``write(f)`` on a temporary file beside ``path``, then rename it over ``path`` (what
    ``write`` returns, e.g. ``f.write``'s byte count, is ignored)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes it private; results are ordinary files
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_torch_save(obj: Any, path: Path) -> None:
    """torch.save through :func:`atomic_write` (temporary file, fsync, rename)."""
    import torch  # here, not at the top: most readers and writers of files never load torch

    atomic_write(Path(path), lambda f: torch.save(obj, f))


def read_torch(path: Path, what: str) -> Any:
    """torch.load of a file of the package's own (CPU tensors, no pickled code); a missing or damaged
    file is a UserError naming ``what`` it should have been ("weights", "perception weights")."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise UserError(f"{what} file not found: {path}")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many kinds for a damaged file
        raise UserError(f"{path}: not a readable {what} file ({type(exc).__name__})") from None


NAME_MAX = 255  # bytes in one path component on Linux file systems


def check_output(path: Path | None, flag: str, *, folder: bool = False) -> None:
    """UserError unless ``path`` (a file, or with ``folder`` a directory) can be written: checked
    before a command's work starts, so that no result is lost to a bad path after hours of work.
    None passes (the option was not given)."""
    if path is None:
        return
    path = Path(path)
    if any(len(part.encode()) > NAME_MAX for part in path.parts):
        raise UserError(f"{flag} {path}: a name in it is longer than {NAME_MAX} bytes")
    if path.exists() and path.is_dir() != folder:
        raise UserError(f"{flag} {path}: is {'a file' if folder else 'a folder'}, not {'a folder' if folder else 'a file'}")
    existing = path if folder and path.exists() else path.parent  # a file is replaced in its folder
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise UserError(f"{flag} {path}: {existing} is a file, not a folder")
    try:  # a trial file, not os.access: that says yes to root, and knows nothing of read-only mounts
        fd, trial = tempfile.mkstemp(prefix=".write-check.", suffix=".tmp", dir=existing)
        os.close(fd)
        os.unlink(trial)
    except OSError as exc:
        raise UserError(f"{flag} {path}: {existing} is not writable ({exc.strerror})") from None


def remove_stale_temporaries(folder: Path) -> list[Path]:
    """Delete what :func:`atomic_write` left in ``folder`` when a kill (SIGKILL, power loss) came
    mid-write; call it only on a folder no other process writes to (a run directory). Returns them."""
    stale = sorted(Path(folder).glob(".*.tmp"))
    for path in stale:
        path.unlink(missing_ok=True)
    return stale


def write_text(path: Path, text: str) -> None:
    """``text`` as UTF-8, written atomically."""
    atomic_write(path, lambda f: f.write(text.encode()))


def read_json(path: Path, what: str) -> Any:
    """The JSON document in ``path`` (a file the caller found), parsed; a UserError of one line for a
    file that is not UTF-8 JSON. ``what``: what it should be, for the message ("a recording")."""
    try:
        return json.loads(Path(path).read_bytes().decode("utf-8"))
    except UnicodeDecodeError:
        raise UserError(f"{path}: not a text file (UTF-8 JSON expected)") from None
    except json.JSONDecodeError as exc:
        raise UserError(f"{path}: not valid JSON (line {exc.lineno})") from None
    except RecursionError:
        raise UserError(f"{path}: nested too deeply to be {what}") from None


def write_json(path: Path, data: Any) -> None:
    """Pretty JSON (numpy scalars and arrays become plain numbers and lists), written atomically."""
    write_text(path, json.dumps(data, indent=2, default=_plain) + "\n")


def _plain(value: Any) -> Any:
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
