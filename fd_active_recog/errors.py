"""Specific exception types: every user-facing failure is one of these, printed as one line."""


class FdError(Exception):
    """Base class of every error this package raises on bad input."""


class ConfigError(FdError):
    """A configuration value, file or command-line option is invalid."""


class MeshError(FdError):
    """A mesh cannot be loaded or is unusable (empty, degenerate)."""


class CameraInfoError(FdError):
    """A camera_info file or intrinsics are missing or malformed."""


class ImageError(FdError):
    """An input image cannot be used (unreadable, empty, wrong encoding or shape)."""


class DatabaseError(FdError):
    """A database file is missing, corrupt, of another format version or inconsistent."""


class BagError(FdError):
    """A bag is missing, not a rosbag2 bag, truncated, or lacks the topics needed."""
