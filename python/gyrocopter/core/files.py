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
