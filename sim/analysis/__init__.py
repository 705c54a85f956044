"""Closed forms and checks that predict or explain runs without running them: the high level's
closed forms and the crossover frequency, and the gain rule's hydraulic assumptions."""

from __future__ import annotations
