"""Why a path given for a file cannot be used, said once for every command: the dump log of
``burden serve`` (``--db``), the files read (``--furnace``, the traces of ``burden replay``) and
the output files of the others (``--plot``, ``--csv``, ...).

A lookup that fails on the way (a loop of symbolic links, a name too long, a folder that cannot
be searched, a file where a folder should be) is said with the operating system's reason and,
where a slip is likely, the fix; it is never a traceback, nor "the folder ... does not exist".
What the user this runs as may not do (read a file, write in a folder) is said with the permission
to give (:func:`denied`); a write that no user may do, on a file system mounted read-only, is said
as such (:func:`read_only`).
Only the standard library is imported: ``burden --help`` must stay cheap.
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path


def permission_fix(may_not: str, instead: str | None = None) -> str:
    """What to do where the user this runs as may not ``may_not``: give it that permission, or choose
    another ``instead`` (a folder, a file)."""
    other = f", or choose another {instead}" if instead else ""
    return f"the user this runs as may not {may_not}; give it that permission{other}"


FIXES = {
    errno.ELOOP: "a symbolic link in the path leads back to itself, or through more links than the system "
                 "follows; fix or remove the link",
    errno.ENAMETOOLONG: "a name in the path is longer than its file system allows (255 bytes on most), or the "
                        "whole path is; give a shorter one",
    errno.EACCES: permission_fix("search a folder in the path", "folder"),
}
"""What a lookup's failure means and what to do, by its error; none for one no slip explains (EIO)."""
NO_FILE_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISCHR, "a character device"),
                 (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a named pipe (FIFO)"), (stat.S_ISSOCK, "a socket"))
"""What is at a path that is no file, by the test of its mode."""


def denied(named: str, done: str, may_not: str, instead: str | None = None) -> str:
    """``"<named> cannot be <done> (Permission denied): "`` and :func:`permission_fix`."""
    return f"{named} cannot be {done} ({os.strerror(errno.EACCES)}): {permission_fix(may_not, instead)}"


def read_only(named: str, done: str, instead: str = "folder") -> str:
    """``"<named> cannot be <done> (Read-only file system): "`` and the fix: mount it read-write, or
    choose another ``instead``."""
    return (f"{named} cannot be {done} ({os.strerror(errno.EROFS)}): the file system that holds it is mounted "
            f"read-only; mount it read-write, or choose another {instead}")


def no_room(named: str, done: str) -> str:
    """``"<named> cannot be <done> (No space left on device): "`` and the fix."""
    return (f"{named} cannot be {done} ({os.strerror(errno.ENOSPC)}): the file system that holds it is full; make "
            "room on it, or choose another folder")


def on_read_only_mount(path: Path) -> bool:
    """Whether ``path`` is on a file system mounted read-only, where no one, root included, may write."""
    try:
        return bool(os.statvfs(path).f_flag & os.ST_RDONLY)
    except OSError:
        return False


def not_writable(path: Path, named: str, done: str, may_not: str, instead: str | None = None) -> str:
    """Why ``path`` (``named``) may not be written: its file system is read-only (:func:`read_only`), or
    this user may not (:func:`denied`)."""
    if on_read_only_mount(path):
        return read_only(named, done, instead or "folder")
    return denied(named, done, may_not, instead)


def unreachable(named: str, error: OSError) -> str:
    """A path (``named``) that could not be looked up: the system's words, and what to do where a slip
    is likely."""
    said = f"{named} cannot be reached ({error.strerror or error})"
    fix = FIXES.get(error.errno)
    return f"{said}: {fix}" if fix else said


def folder_problem(folder: Path) -> str | None:
    """Why no file can be put in ``folder``: it does not exist, it or a folder above it is a file,
    or it cannot be reached (the system's reason); ``None`` if it is a folder."""
    try:
        found = folder.stat()
    except OSError as exc:
        if exc.errno == errno.ENOENT:
            return f"the folder {folder} does not exist; create it first"
        return _lookup_failed(folder, f"the folder {folder}", exc)
    return None if stat.S_ISDIR(found.st_mode) else not_a_folder(folder, found)


def file_problem(path: Path, stored: bool = False) -> str | None:
    """Why ``path`` cannot be a file to open or create: :func:`folder_problem` of its folder, the
    path a folder (or, for a file data is ``stored`` in, anything but a file: :func:`not_a_file`),
    or the path itself out of reach; ``None`` if a file is there or none is yet. An output may be
    a device or a pipe (``/dev/stdout``); a database may not."""
    problem = folder_problem(path.parent)
    if problem is not None:
        return problem
    try:
        found = path.stat()
    except FileNotFoundError:
        return None
    except OSError as exc:
        return unreachable(str(path), exc)
    return not_a_file(str(path), found) if stored or stat.S_ISDIR(found.st_mode) else None


def input_problem(path: Path, named: str | None = None) -> str | None:
    """Why ``path`` (``named`` so in the message; itself by default) is no file to read: there is
    none, it cannot be looked up, it is no file (:func:`not_a_file`), or this user may not read it,
    checked before it is opened: reading a named pipe waits for a writer, and a device may never end."""
    named = named or str(path)
    try:
        found = path.stat()
    except FileNotFoundError:
        return f"{named} does not exist"
    except OSError as exc:
        return _lookup_failed(path.parent, named, exc)
    problem = not_a_file(named, found)
    if problem is None and not os.access(path, os.R_OK):
        return denied(named, "read", "read it", "file")
    return problem


def not_a_file(named: str, found: os.stat_result) -> str | None:
    """Why what ``named`` names (``found``) is no file to read or keep data in (:func:`no_file`), and
    what to do; ``None`` for a file."""
    problem = no_file(named, found)
    return f"{problem}; give a file's name" if problem else None


def no_file(named: str, found: os.stat_result) -> str | None:
    """``"<named> is a named pipe (FIFO), not a file"`` for a folder, a device, a named pipe or a
    socket (``found`` its status); ``None`` for a file."""
    kind = next((kind for is_kind, kind in NO_FILE_KINDS if is_kind(found.st_mode)), None)
    return None if kind is None else f"{named} is {kind}, not a file"


def not_a_folder(path: Path, found: os.stat_result) -> str:
    return f"{path} is a file, not a folder" if stat.S_ISREG(found.st_mode) else f"{path} is not a folder"


def _lookup_failed(folder: Path, named: str, error: OSError) -> str:
    """Why a lookup under ``folder`` failed: a file where one of its folders should be ("not a
    directory"), else :func:`unreachable`."""
    above = _file_above(folder) if error.errno == errno.ENOTDIR else None
    return above or unreachable(named, error)


def _file_above(folder: Path) -> str | None:
    """:func:`not_a_folder` of the first of ``folder``'s folders that is none, where its lookup said
    "not a directory" (``None`` if it changed meanwhile)."""
    for above in [*reversed(folder.parents), folder]:
        try:
            found = above.stat()
        except OSError:
            return None
        if not stat.S_ISDIR(found.st_mode):
            return not_a_folder(above, found)
    return None
