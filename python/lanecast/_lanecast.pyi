"""Type stubs of the extension module lanecast._lanecast."""

from typing import Any, Dict, List, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

PROTOCOL_VERSION: int
DEFAULT_SERVICE: str
SLOT_NAMES: List[str]
CLASS_NAMES: List[str]
LATERAL_NAMES: List[str]
LONGITUDINAL_NAMES: List[str]

GroupDict = Dict[str, Any]
"""One group in the JSON form of `lanecast predict --input` (examples/group.json)."""

class Groups:
    """Vehicle groups ready to send."""

    @staticmethod
    def from_arrays(
        states: npt.ArrayLike,
        *,
        sample_period_s: float = 0.2,
        lengths: Optional[npt.ArrayLike] = None,
        widths: Optional[npt.ArrayLike] = None,
        classes: Optional[npt.ArrayLike] = None,
        node_ids: Optional[npt.ArrayLike] = None,
        stream_ids: Optional[npt.ArrayLike] = None,
        sequences: Optional[npt.ArrayLike] = None,
    ) -> "Groups":
        """states (B, T, 9, 4) or (T, 9, 4) of [x, y, vx, vy], NaN where absent; per slot
        (B, 9) lengths, widths, classes, node_ids; per group (B,) stream_ids, sequences."""
    @staticmethod
    def from_dicts(dicts: Union[GroupDict, Sequence[GroupDict]]) -> "Groups": ...
    def states(self) -> npt.NDArray[np.float32]:
        """(B, T, 9, 4) float32, NaN where absent."""
    @property
    def node_ids(self) -> List[List[int]]: ...
    def __len__(self) -> int: ...
    def __add__(self, other: "Groups") -> "Groups": ...

class FrameBuilder:
    """Tracked objects per tick in, vehicle groups out (the neighbour rule of the training data)."""

    def __init__(self, history_len: int = 16, sample_period_s: float = 0.2, max_range_m: Optional[float] = None) -> None: ...
    def push_tick(
        self,
        timestamp_s: float,
        ids: npt.ArrayLike,
        positions: npt.ArrayLike,
        lanes: npt.ArrayLike,
        lengths: Optional[npt.ArrayLike] = None,
        widths: Optional[npt.ArrayLike] = None,
        classes: Optional[npt.ArrayLike] = None,
    ) -> None: ...
    def build(self, target_ids: Sequence[int], stream_id: int = 0, sequence: int = 0) -> Groups: ...
    def assign_slots(self, target_id: int) -> Optional[List[int]]: ...
    @property
    def is_full(self) -> bool: ...
    def clear(self) -> None: ...
    def __len__(self) -> int: ...

class Predictions:
    """The answers of one request as numpy arrays, one row per group (NaN rows where not predicted)."""

    def __len__(self) -> int: ...
    def __getitem__(self, i: int) -> Dict[str, Any]:
        """Prediction i as `lanecast predict --json` prints it."""
    def to_dicts(self) -> List[Dict[str, Any]]: ...
    @property
    def status(self) -> npt.NDArray[np.uint32]: ...
    @property
    def ok(self) -> npt.NDArray[np.bool_]: ...
    @property
    def errors(self) -> List[Optional[str]]: ...
    @property
    def stream_id(self) -> npt.NDArray[np.uint64]: ...
    @property
    def target_id(self) -> npt.NDArray[np.uint64]: ...
    @property
    def sequence(self) -> npt.NDArray[np.uint64]: ...
    @property
    def model_version(self) -> npt.NDArray[np.uint64]: ...
    @property
    def daemon_ns(self) -> npt.NDArray[np.uint64]: ...
    @property
    def sample_period_s(self) -> float: ...
    @property
    def lateral(self) -> npt.NDArray[np.float32]:
        """(B, F, 3): keep, left, right."""
    @property
    def longitudinal(self) -> npt.NDArray[np.float32]:
        """(B, F, 3): constant, accelerate, decelerate."""
    @property
    def fused(self) -> npt.NDArray[np.float32]:
        """(B, F, 5): mu_x, mu_y, sigma_x, sigma_y, rho."""
    @property
    def modes(self) -> npt.NDArray[np.float32]:
        """(B, 9, F, 5), mode index 3 * lateral + longitudinal."""
    @property
    def mode_probability(self) -> npt.NDArray[np.float32]: ...
    @property
    def interaction_history(self) -> npt.NDArray[np.float32]: ...
    @property
    def interaction_future(self) -> npt.NDArray[np.float32]: ...

class Client:
    """A connection to lanecastd; one per thread."""

    def __init__(
        self,
        service: str = "lanecast",
        *,
        max_groups: int = 64,
        max_in_flight: int = 4,
        wait: str = "block",
        timeout_s: float = 5.0,
        budget_s: float = 0.0,
    ) -> None: ...
    def predict(
        self,
        groups: Union[Groups, npt.ArrayLike, GroupDict, Sequence[GroupDict]],
        timeout_s: Optional[float] = None,
    ) -> Predictions: ...
    @property
    def service(self) -> str: ...

def status(service: str = "lanecast", timeout_s: float = 2.0) -> Dict[str, Any]:
    """The readiness probe: the status record as `lanecast stats --json` prints it."""

def reload(service: str = "lanecast", timeout_s: float = 30.0) -> str:
    """Reload the daemon's weights file (as SIGHUP does); the model version now serving (hex).

    Raises ReloadError with the daemon's reason when the file fails validation."""
