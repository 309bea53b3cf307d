"""Output files: nothing is overwritten silently (docs/architecture.md,
"Conventions"). The message names the file and the caller's own way to
allow it (a CLI's ``--force``, a block's ``Overwrite`` parameter, a
function's ``force=True``), so algorithm modules never quote a CLI flag.
"""
from __future__ import annotations

import os


def refuse_overwrite(path, force, allow="force=True", what="it"):
    """Raise FileExistsError if ``path`` exists and not ``force``.

    ``allow`` is how the caller's user permits overwriting (e.g. "--force",
    "the Overwrite parameter"); ``what`` names the thing ("a recording").
    """
    if not force and os.path.lexists(path):
        raise FileExistsError(f"{path} exists; refusing to overwrite {what} (use {allow})")


def flush_to_disk(f):
    """Flush a file object and fsync it: what it holds survives a power cut."""
    f.flush()
    os.fsync(f.fileno())


class OutputWriteError(OSError):
    """Writing an output failed (disk full, file-size limit, ...): names the
    file; nothing was left under its final name."""


def _tmp_path(path):
    head, tail = os.path.split(path)
    return os.path.join(head, f".{tail}.tmp{os.getpid()}")


class atomic_write:
    """``with atomic_write(path, "w") as f:`` writes ``path`` all or nothing.

    The content goes to a hidden temporary file beside ``path``, which is
    flushed, fsync'ed and renamed over ``path`` when the block ends without
    an error; after an error (a full disk, a file-size limit, an exception
    of the caller) the temporary file is removed, so a kill or a write
    error never leaves a truncated file under the final name. A write error
    is raised as ``OutputWriteError`` naming ``path``. Overwriting is the
    caller's decision (``refuse_overwrite`` first).
    """

    def __init__(self, path, mode="w", **open_kwargs):
        if mode not in ("w", "wb"):
            raise ValueError(f"atomic_write: mode must be 'w' or 'wb', got {mode!r}")
        self.path = str(path)
        self.mode = mode
        self.open_kwargs = open_kwargs
        self.tmp = _tmp_path(self.path)
        self._f = None

    def __enter__(self):
        try:
            self._f = open(self.tmp, self.mode, **self.open_kwargs)
        except OSError as exc:
            raise _named(exc, self.path) from exc
        return self._f

    def __exit__(self, exc_type, exc, tb):
        f, self._f = self._f, None
        try:
            if exc_type is None:
                flush_to_disk(f)
            f.close()
            if exc_type is None:
                os.replace(self.tmp, self.path)
                return False
        except OSError as err:
            _discard(f, self.tmp)
            raise _named(err, self.path) from err
        _discard(f, self.tmp)
        if isinstance(exc, OSError) and not isinstance(exc, OutputWriteError):
            raise _named(exc, self.path) from exc
        return False


def _discard(f, tmp):
    """Close and remove a temporary file, ignoring what a full disk may say."""
    try:
        f.close()
    except OSError:
        pass
    try:
        os.remove(tmp)
    except OSError:
        pass


def _named(exc, path):
    """An OutputWriteError naming ``path`` for an OSError raised while writing it."""
    return OutputWriteError(exc.errno, f"{exc.strerror or exc} while writing it; nothing was "
                                       f"left under that name", path)


def write_text_atomic(path, text):
    """Write ``text`` to ``path`` all or nothing (``atomic_write``)."""
    with atomic_write(path, "w") as f:
        f.write(text)
def not_a_file(path):
    """Why ``path`` cannot be read as a regular file ("not found", "is a
    directory", "is a FIFO", "is a device", "is a symlink loop", ...), or
    None when it is one. Inputs name the real cause instead of "not found"
    (a FIFO or /dev/zero would otherwise block or read for ever)."""
    import errno
    import stat

    try:
        st = os.stat(path)
    except FileNotFoundError:
        return "is a dangling symlink" if os.path.islink(path) else "not found"
    except PermissionError:
        return "cannot be read (permission denied)"
    except ValueError:
        return "is no valid path (it holds a NUL character)"
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            return "is a symlink loop"
        return f"cannot be read ({exc.strerror or exc})"
    mode = st.st_mode
    if stat.S_ISREG(mode):
        return None
    if stat.S_ISDIR(mode):
        return "is a directory, not a file"
    if stat.S_ISFIFO(mode):
        return "is a FIFO (named pipe), not a file"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "is a device, not a file"
    if stat.S_ISSOCK(mode):
        return "is a socket, not a file"
    return "is not a regular file"
