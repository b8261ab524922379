"""Worlds: grids, continuous geometry, generators, map IO and world analysis shared by everyone."""
from .errors import FileFormatError, ParameterError, TrapbenchError, UnknownNameError, WorldError
from .world import Cell, World

__all__ = ["Cell", "FileFormatError", "ParameterError", "TrapbenchError", "UnknownNameError", "World", "WorldError"]
