"""A live lanecastd for the tests: $LANECASTD, else target/debug or target/release of the repo."""

import os
import pathlib
import signal
import subprocess
import time
import uuid

import pytest

import lanecast

ROOT = pathlib.Path(__file__).resolve().parents[2]


def lanecastd_path() -> pathlib.Path:
    if "LANECASTD" in os.environ:
        return pathlib.Path(os.environ["LANECASTD"])
    for profile in ("debug", "release"):
        candidate = ROOT / "target" / profile / "lanecastd"
        if candidate.is_file():
            return candidate
    raise RuntimeError("no lanecastd: build it (cargo build -p lanecastd) or set LANECASTD")


class Daemon:
    def __init__(self, service: str, *extra: str):
        self.service = service
        env = dict(os.environ, RUST_LOG="warn")
        self.process = subprocess.Popen(
            [str(lanecastd_path()), "--service", service, "--wait", "block", *extra], env=env
        )
        deadline = time.monotonic() + 60
        while True:
            try:
                lanecast.status(service, timeout_s=1.0)
                return
            except lanecast.LanecastError:
                if self.process.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(f"lanecastd on {service!r} never came up")

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            self.process.wait(timeout=30)


def unique_service(tag: str) -> str:
    return f"lcpy-{tag}-{os.getpid()}-{uuid.uuid4().hex[:8]}"


@pytest.fixture(scope="session")
def daemon():
    d = Daemon(unique_service("session"))
    yield d
    d.stop()


@pytest.fixture(scope="session")
def example_group() -> dict:
    import json

    return json.loads((ROOT / "examples" / "group.json").read_text())
