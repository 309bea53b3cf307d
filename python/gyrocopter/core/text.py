"""Text from data (tag names from a scenario or a recording) made safe for
every output: spreadsheets, XML, the web page (docs/architecture.md,
"Conventions").

* ``check_name``: a name with control characters (NUL, ESC, newlines, ...)
  is refused where it enters, with the key named, so no export can be made
  invalid by it (a NUL makes KML invalid XML).
* ``csv_cell``: a text cell starting with ``=``, ``+``, ``-``, ``@``, tab or
  carriage return is prefixed with ``'`` (OWASP "CSV injection"), so a
  spreadsheet shows it as text instead of running it as a formula
  (``=HYPERLINK("http://evil","x")``). Numbers are written as they are.
* ``xml_text``: characters XML 1.0 cannot hold replaced by U+FFFD, for the
  exports that did not come through ``check_name``.
"""
from __future__ import annotations

import re
import unicodedata

FORMULA_PREFIXES = ("=", "+", "-", "@", "\t", "\r")
MAX_NAME_CHARS = 200
_NOT_XML = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ufffe\uffff]")


def check_name(key, name):
    """``name`` as a clean string, or ValueError naming ``key``."""
    if not isinstance(name, str):
        raise ValueError(f"{key}: a name must be text, got {name!r}")
    bad = [c for c in name if unicodedata.category(c) in ("Cc", "Cs")]
    if bad:
        raise ValueError(f"{key}: the name {name!r} holds control characters "
                         f"({', '.join(sorted({repr(c) for c in bad}))}); refused so every "
                         f"export stays valid")
    if len(name) > MAX_NAME_CHARS:
        raise ValueError(f"{key}: a name may have at most {MAX_NAME_CHARS} characters, "
                         f"got {len(name)}")
    return name


def csv_cell(value):
    """A CSV cell that no spreadsheet reads as a formula (module docstring)."""
    if isinstance(value, str) and value.startswith(FORMULA_PREFIXES):
        return "'" + value
    return value


def xml_text(text):
    """``text`` with the characters XML 1.0 forbids replaced by U+FFFD."""
    return _NOT_XML.sub("\ufffd", str(text))
