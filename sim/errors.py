"""Typed errors. Every bad input is reported as one of these, naming the file or setting at fault.

The CLI scripts catch `TestbedError` and print its message without a traceback.
"""


class TestbedError(Exception):
    """Base class of all errors the testbed raises on purpose."""

    __test__ = False  # not a pytest test class despite the name


class ConfigError(TestbedError, ValueError):
    """A parameter or setting is out of range, of the wrong shape, or unknown."""


class MotionFileError(TestbedError, ValueError):
    """A motion file (AMASS .npz, BVH, rig map) is missing, empty, truncated or corrupt."""


class RecordingError(TestbedError, ValueError):
    """A saved Recording cannot be read or does not match the schema."""


class DatasetError(TestbedError, ValueError):
    """A dataset shard or manifest is missing, truncated, corrupt, inconsistent or fails its checksum."""
