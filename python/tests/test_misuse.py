"""What a hurried caller does, answered with a clear exception and no damage: Ctrl-C during a
wait, a Client on another thread or across a fork, ticks the frame builder cannot place, and
numbers numpy's own casts would wrap."""

import copy
import gc
import os
import signal
import threading
import time

import numpy as np
import pytest

import lanecast
from conftest import Daemon, unique_service


def test_ctrl_c_interrupts_a_wait_and_leaves_the_client_usable(example_group):
    # Python's own Ctrl-C handler, as in a terminal: a background job (CI) starts with SIGINT
    # ignored, and Python then installs none.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    d = Daemon(unique_service("sigint"))
    client = lanecast.Client(d.service, max_in_flight=1)
    try:
        for _ in range(2):
            d.process.send_signal(signal.SIGSTOP)
            # The timer is a Python thread: it can only send the signal if the wait released the
            # GIL, else the wait runs out its timeout first (DaemonTimeoutError).
            threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT)).start()
            with pytest.raises(KeyboardInterrupt):
                client.predict(example_group, timeout_s=20.0)
            d.process.send_signal(signal.SIGCONT)
            # With max_in_flight=1 a request left in flight would make this a LimitError.
            assert client.predict(example_group, timeout_s=20.0).ok.all()
    finally:
        signal.signal(signal.SIGINT, previous)
        d.process.send_signal(signal.SIGCONT)
        d.stop()


def connected(service: str, want: int) -> int:
    deadline = time.monotonic() + 10
    while (n := lanecast.status(service)["connected_clients"]) != want and time.monotonic() < deadline:
        time.sleep(0.1)
    return n


def test_a_client_stays_on_its_thread_and_is_released_on_any(example_group):
    d = Daemon(unique_service("threads"))
    try:
        made = []
        maker = threading.Thread(target=lambda: made.append(lanecast.Client(d.service)))
        maker.start()
        maker.join()
        with pytest.raises(RuntimeError, match="belongs to the thread that made it"):
            made[0].predict(example_group)
        assert connected(d.service, 1) == 1
        made.clear()  # the last reference goes on this thread, not the one that made it
        gc.collect()
        assert connected(d.service, 0) == 0
    finally:
        d.stop()


def test_a_forked_child_is_refused_and_the_parent_keeps_its_client(daemon, example_group):
    client = lanecast.Client(daemon.service)
    assert client.predict(example_group).ok.all()
    pid = os.fork()
    if pid == 0:  # the child: refused, then it drops the parent's client
        code = 1
        try:
            client.predict(example_group)
        except lanecast.BadRequestError as e:
            code = 0 if "before a fork" in str(e) else 2
        except BaseException:
            code = 3
        del client
        gc.collect()
        os._exit(code)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0
    for _ in range(50):
        assert client.predict(example_group).ok.all()


def test_the_frame_builder_refuses_ticks_it_cannot_place():
    fb = lanecast.FrameBuilder()
    fb.push_tick(1.0, [1, 2], [[0.0, 0.0], [20.0, 0.0]], [0, 0])
    refused = [
        (1.0, [1], "not after the last one"),
        (0.5, [1], "not after the last one"),
        (float("nan"), [1], "give a finite time"),
        (1.2, [1, 1], "track id 1 appears twice"),
        (1.2, [1, 0], "object 1 of the tick .* has track id 0"),
        (1.2, [-1], "ids.*-1"),
        (1.2, np.array([-1]), r"ids\[0\] = -1"),
    ]
    for t, ids, why in refused:
        with pytest.raises(lanecast.GroupError, match=why):
            fb.push_tick(t, ids, [[0.0, 0.0]] * len(ids), [0] * len(ids))
    with pytest.raises(lanecast.GroupError, match=r"lanes\[0\] = 4294967296"):
        fb.push_tick(1.2, [1], [[0.0, 0.0]], np.array([2**32]))


def test_a_tick_the_tracker_missed_is_a_missing_step():
    fb = lanecast.FrameBuilder(history_len=4)
    for k in range(6):  # a 2.5 Hz tracker: every other 0.2 s step is seen
        fb.push_tick(0.4 * k, [1], [[12.0 * k, 0.0]], [0])
    states = fb.build([1]).states()
    assert (~np.isnan(states[0, :, 0, 0])).tolist() == [False, True, False, True]
    assert states[0, -1, 0, 0] == 60.0 and states[0, -1, 0, 2] == pytest.approx(30.0)


def test_numbers_numpy_would_wrap_are_refused(example_group):
    states = np.zeros((16, 9, 4))
    refused = [
        ({"classes": np.full((1, 9), 256)}, r"classes\[0, 0\] = 256"),
        ({"classes": np.full((1, 9), 1.9)}, r"classes\[0, 0\] = 1.9"),
        ({"node_ids": np.full((1, 9), -1)}, r"node_ids\[0, 0\] = -1"),
        ({"stream_ids": [-5]}, "stream_ids"),
        ({"sample_period_s": float("nan")}, "sample_period_s"),
    ]
    for kwargs, why in refused:
        with pytest.raises(lanecast.GroupError, match=why):
            lanecast.Groups.from_arrays(states, **kwargs)
    with pytest.raises(lanecast.GroupError, match=r"states: want a \(groups, steps, 9, 4\)"):
        lanecast.Groups.from_arrays(np.zeros((16, 9)))
    with pytest.raises(lanecast.BadRequestError, match="at most 65535 groups"):
        lanecast.Client(unique_service("none"), max_groups=10**7)
    numpy_scalars = copy.deepcopy(example_group)
    numpy_scalars["nodes"][0]["length"] = np.float32(4.5)
    assert len(lanecast.Groups.from_dicts(numpy_scalars)) == 1
