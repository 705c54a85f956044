"""Process plumbing: interruptions and signals, progress bars, the Dask worker preload."""

from __future__ import annotations
