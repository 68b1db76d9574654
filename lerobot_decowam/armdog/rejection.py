"""Why an episode cannot be converted: the stable quarantine reason codes and their exception."""

from __future__ import annotations

# Quarantine reason codes (stable, documented in docs/armdog_conversion.md).
REASONS = ("unreadable", "schema", "missing_stream", "non_monotonic", "dropout", "duplicate", "too_short", "non_finite")


class Rejected(Exception):
    """An episode that cannot be converted; `reason` is one of `REASONS`."""

    def __init__(self, reason: str, detail: str):
        if reason not in REASONS:
            raise ValueError(f"reason must be one of {REASONS}, got {reason!r}")
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail
