"""Python client of lanecastd: GIMTP multimodal trajectory predictions over iceoryx2 shared memory.

    import lanecast, json
    client = lanecast.Client("lanecast")
    p = client.predict(json.load(open("examples/group.json")))
    p.fused        # (1, 25, 5) numpy: mu_x, mu_y, sigma_x, sigma_y, rho per future step
    p.modes        # (1, 9, 25, 5) one trajectory per intention mode
    p[0]           # the same prediction as `lanecast predict --json` prints
"""

from . import errors
from ._lanecast import (
    CLASS_NAMES,
    DEFAULT_SERVICE,
    LATERAL_NAMES,
    LONGITUDINAL_NAMES,
    PROTOCOL_VERSION,
    SLOT_NAMES,
    Client,
    FrameBuilder,
    Groups,
    Predictions,
    reload,
    status,
)
from .errors import (
    BadRequestError,
    DaemonTimeoutError,
    GroupError,
    LanecastError,
    LimitError,
    NoDaemonError,
    RejectedError,
    ReloadError,
    TransportError,
)

__all__ = [
    "CLASS_NAMES",
    "DEFAULT_SERVICE",
    "LATERAL_NAMES",
    "LONGITUDINAL_NAMES",
    "PROTOCOL_VERSION",
    "SLOT_NAMES",
    "Client",
    "FrameBuilder",
    "Groups",
    "Predictions",
    "reload",
    "status",
    "errors",
    "BadRequestError",
    "DaemonTimeoutError",
    "GroupError",
    "LanecastError",
    "LimitError",
    "NoDaemonError",
    "RejectedError",
    "ReloadError",
    "TransportError",
]
