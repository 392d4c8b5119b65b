"""The exit codes of every `flexsat` command, and the errors that map to them (app/cli.py applies them).

    0    success: the command did what it was asked, every check passed
    1    a check failed: the command ran to its end, but a verdict is negative (`validate`: a fidelity check)
    2    usage or configuration error, found before anything ran: a bad option (`--out` an existing file,
         `--reference` a folder without results), an input file that does not exist, a configuration,
         parameter or system file that breaks its schema or the coupling checks; the message names the
         file, the field or the option
    3    a run that could not complete: an FMU failed or refused a step, a build failed; the results up to
         the failure are kept and summary.json (for `run`) says why
    130  interrupted (SIGINT, Ctrl-C): the rows so far are kept, the message says at which time
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

OK = 0
CHECK_FAILED = 1
USAGE = 2
INCOMPLETE = 3
INTERRUPTED = 130

EPILOG = ("exit codes: 0 success; 1 a check failed; 2 usage or configuration error (nothing ran); "
          "3 a run that could not complete (results so far kept); 130 interrupted (Ctrl-C)")


class UsageError(ValueError):
    """A command-line argument is wrong (exit code 2); the message names the option."""


def output_dir(path: str | Path, option: str = "--out") -> Path:
    """Folder `path`, created if needed and checked writable; UsageError naming `option` if it cannot be."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UsageError(f"{option} {path}: is an existing file, not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as exc:
        raise UsageError(f"{option} {path}: cannot write there ({exc.strerror or exc})") from None
    return path


def output_file(path: str | Path, option: str = "--out") -> Path:
    """File `path` whose folder exists or can be made and is writable; UsageError naming `option` if not."""
    path = Path(path)
    if path.is_dir():
        raise UsageError(f"{option} {path}: is a folder, not a file")
    output_dir(path.parent if str(path.parent) else ".", f"{option} {path}: its folder")
    if path.exists() and not os.access(path, os.W_OK):
        raise UsageError(f"{option} {path}: the file is not writable")
    return path


def input_folder(path: str | Path, option: str, needs: str) -> Path:
    """An existing folder holding file `needs`; UsageError naming `option` if not."""
    path = Path(path)
    if not path.is_dir():
        raise UsageError(f"{option} {path}: no such folder")
    if not (path / needs).is_file():
        raise UsageError(f"{option} {path}: holds no {needs}")
    return path
