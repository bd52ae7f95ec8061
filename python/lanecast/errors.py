"""Exceptions of the lanecast client. Their messages are those of the Rust client and the CLI."""


class LanecastError(Exception):
    """Base of every lanecast error."""


class NoDaemonError(LanecastError, ConnectionError):
    """No lanecastd serves the service name (never started, stopped, or died)."""


class DaemonTimeoutError(LanecastError, TimeoutError):
    """A lanecastd holds the service but did not answer in time (overloaded, hung or stopped)."""


class BadRequestError(LanecastError, ValueError):
    """No groups, more than the client's max_groups, a bad service name, timeout or wait
    strategy, or a Client used in a child forked after it connected."""


class LimitError(LanecastError):
    """A limit of the client or the daemon was reached; the message says which and how to raise it."""


class RejectedError(LanecastError):
    """lanecastd rejected the whole request (protocol mismatch, too many groups, malformed)."""


class TransportError(LanecastError, OSError):
    """An iceoryx2 operation failed."""


class ReloadError(LanecastError):
    """The daemon could not load or validate its weights file again; the old model keeps serving."""


class GroupError(LanecastError, ValueError):
    """A group given as arrays or dicts is malformed; the message names the field."""


__all__ = [
    "LanecastError",
    "NoDaemonError",
    "DaemonTimeoutError",
    "BadRequestError",
    "LimitError",
    "RejectedError",
    "TransportError",
    "GroupError",
    "ReloadError",
]
