"""Fixtures shared by the test modules that run daemon processes."""

from tests.test_daq_e2e import daemon_factory  # noqa: F401 - `insd run` in a subprocess
