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
