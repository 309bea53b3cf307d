"""Time conventions at the file boundaries (docs/architecture.md "Time").

Inside the project time is float seconds on the receiver clock; files
(SigMF core:datetime, scenario start_time) carry ISO 8601 UTC text.
"""
from __future__ import annotations

from datetime import datetime, timezone


def iso_utc(epoch_s):
    """UNIX seconds -> 'YYYY-MM-DDTHH:MM:SS.ffffffZ' (SigMF core:datetime)."""
    dt = datetime.fromtimestamp(epoch_s, tz=timezone.utc)
    return dt.strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def parse_iso_utc(text):
    """ISO 8601 UTC time ('2026-01-01T00:00:00Z', or with an offset) -> UNIX seconds.

    A time without a zone is taken as UTC.
    """
    s = text.strip()
    if s.endswith("Z"):
        s = s[:-1] + "+00:00"
    dt = datetime.fromisoformat(s)
    if dt.tzinfo is None:
        dt = dt.replace(tzinfo=timezone.utc)
    return dt.timestamp()
