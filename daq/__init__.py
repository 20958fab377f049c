"""The daemon and the command line: wires hal's samples into ins' navigator."""

from daq.numbacache import point_numba_cache

point_numba_cache()
