"""Demonstrations: the versioned on-disk format, recording policies, and the CMU pipeline."""

from coil.demos.format import DemonstrationFormatError, Demonstrations

__all__ = ["DemonstrationFormatError", "Demonstrations"]
