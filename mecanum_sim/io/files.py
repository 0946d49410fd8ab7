"""Output files that are complete or not there: checks before a run, atomic writes after it.

Every file mecanum-sim writes (recordings, metrics JSON, Markdown tables,
figures, trained ANFIS files, training data) goes through
:func:`atomic_output`: the content is written under a temporary name in the
target's folder (the same file system, so the rename is atomic) and renamed
over the target on success; on any error or interrupt the temporary file is
removed and an existing target keeps its old content. :func:`check_output_file`
and :func:`probe_folder` fail before any work is spent on a target that cannot
be written, and :func:`protect_files` before an output would overwrite another
output or an input. Every failure is one project error naming the file and the reason.
"""

from __future__ import annotations

import json
import os
import uuid
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path

from mecanum_sim.errors import ConfigError, MecanumSimError

__all__ = [
    "atomic_output",
    "check_output_file",
    "json_text",
    "probe_folder",
    "protect_files",
    "same_file",
    "write_text_atomic",
]

ErrorType = type[MecanumSimError]


def _create_new(path: Path) -> None:
    """Create ``path`` empty, failing if it exists; mode 0o666 minus the umask (mkstemp would give 0o600)."""
    os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))


def _temporary(folder: Path, name: str, what: str, error: ErrorType) -> Path:
    """Create an empty, uniquely named hidden file ``.<stem>.<random>.tmp<suffix>`` in ``folder``.

    It keeps the target's suffix, for writers that choose the format by the
    file name (ffmpeg does).
    """
    target = Path(name)
    tmp = folder / f".{target.stem}.{uuid.uuid4().hex[:12]}.tmp{target.suffix}"
    try:
        _create_new(tmp)
    except OSError as exc:
        raise error(f"Cannot write {what}: folder {str(folder)!r} is not writable ({exc.strerror or exc}).") from None
    return tmp


def probe_folder(folder: str | os.PathLike, what: str, error: ErrorType = ConfigError) -> None:
    """Create and remove a file in ``folder``: permission bits alone do not tell (root, read-only mounts, ACLs).

    Args:
        folder: The folder to write into.
        what: What is to be written there, for the message (e.g. ``"figures into 'out'"``).
        error: The project error type to raise.

    Raises:
        MecanumSimError: ``error``, when no file can be created in ``folder``.
    """
    _temporary(Path(folder), "mecanum-sim-probe", what, error).unlink()


def check_output_file(file: str | os.PathLike, what: str, error: ErrorType = ConfigError) -> Path:
    """Fail before any work if ``file`` cannot be written as a regular file.

    Args:
        file: The target file; its folder must exist and be writable.
        what: What the file holds, for the message (e.g. ``"metrics JSON"``).
        error: The project error type to raise.

    Returns:
        ``file`` as a :class:`~pathlib.Path`.

    Raises:
        MecanumSimError: ``error``, when the folder is missing, not a folder or
            unwritable, or ``file`` exists and is not a regular file.
    """
    path = Path(file)
    target = f"{what} {str(path)!r}"
    folder = path.parent
    if not folder.is_dir():
        state = "is not a folder" if folder.exists() else "does not exist"
        raise error(f"Cannot write {target}: folder {str(folder)!r} {state}.")
    if path.exists() and not path.is_file():
        kind = "a folder" if path.is_dir() else "not a regular file"
        raise error(f"Cannot write {target}: it is {kind}.")
    probe_folder(folder, target, error)
    return path


@contextmanager
def atomic_output(file: str | os.PathLike, what: str, error: ErrorType = ConfigError) -> Iterator[Path]:
    """Yield a temporary file beside ``file`` to write; rename it over ``file`` when the block succeeds.

    On any exception (``KeyboardInterrupt`` included) the temporary file is
    removed and ``file`` is left as it was; an ``OSError`` becomes ``error``.

    Args:
        file: The target file.
        what: What the file holds, for the message.
        error: The project error type an ``OSError`` becomes.
    """
    path = Path(file)
    tmp = _temporary(path.parent, path.name, f"{what} {str(path)!r}", error)
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as exc:
        raise error(f"Cannot write {what} {str(path)!r}: {exc.strerror or exc}.") from None
    finally:
        tmp.unlink(missing_ok=True)


def write_text_atomic(file: str | os.PathLike, text: str, what: str, error: ErrorType = ConfigError) -> None:
    """Write ``text`` (UTF-8) to ``file`` atomically (see :func:`atomic_output`)."""
    check_output_file(file, what, error)
    with atomic_output(file, what, error) as tmp:
        tmp.write_text(text, encoding="utf-8")


def _json_default(value):
    """JSON encoding of numpy arrays and scalars (as lists and numbers), anything else as its ``str``."""
    import numpy as np

    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return str(value)


def json_text(doc) -> str:
    """``doc`` as indented JSON text with a final newline (numpy values converted to lists and numbers)."""
    return json.dumps(doc, indent=2, default=_json_default) + "\n"


def write_json_atomic(file: str | os.PathLike, doc, what: str, error: ErrorType = ConfigError) -> None:
    """Write ``doc`` as indented JSON to ``file`` atomically."""
    write_text_atomic(file, json_text(doc), what, error)


def same_file(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """Whether two paths name one file: equal once resolved (symbolic links followed), or one inode (hard links)."""
    if Path(a).resolve() == Path(b).resolve():
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _named(files: Mapping[str, object]) -> list[tuple[str, str]]:
    """(option, file) pairs of ``files`` (a value may be one file, several, or None); ``-`` (stdout) left out."""
    pairs = []
    for option, value in files.items():
        many = value if isinstance(value, (list, tuple, set, frozenset)) else [value]
        pairs += [(option, os.fspath(v)) for v in many if v is not None and os.fspath(v) != "-"]
    return pairs


def protect_files(outputs: Mapping[str, object], inputs: Mapping[str, object] | None = None) -> None:
    """Refuse, before any work, an output that would overwrite another output or an input of the command.

    Args:
        outputs: Option (e.g. ``"--json"``) -> the file it writes, or None when unused.
        inputs: Option (e.g. ``"--path"``) -> the file or files the command reads, or None.

    Raises:
        ConfigError: Two names of one file (see :func:`same_file`), naming both options.
    """
    written, read = _named(outputs), _named(inputs or {})
    for i, (option_a, file_a) in enumerate(written):
        for option_b, file_b in written[i + 1 :]:
            if same_file(file_a, file_b):
                raise ConfigError(
                    f"{option_a} {file_a!r} and {option_b} {file_b!r} are the same file; give each output its own file"
                )
        for option_b, file_b in read:
            if same_file(file_a, file_b):
                raise ConfigError(
                    f"{option_a} {file_a!r} and the input {option_b} {file_b!r} are the same file; "
                    f"writing it would destroy the input: give {option_a} another file"
                )
