"""The Python package against a live lanecastd over real iceoryx2 shared memory."""

import copy
import json
import os
import shutil
import signal
import subprocess
import sys

import numpy as np
import pytest

import lanecast
from conftest import Daemon, ROOT, unique_service


def cli(*args: str) -> subprocess.CompletedProcess:
    exe = os.environ.get("LANECAST_CLI") or str(ROOT / "target" / "debug" / "lanecast")
    return subprocess.run([exe, *args], capture_output=True, text=True, env=dict(os.environ, RUST_LOG="warn"))


def test_dict_in_dict_out_matches_the_cli(daemon, example_group):
    client = lanecast.Client(daemon.service)
    p = client.predict(example_group)
    assert len(p) == 1 and p.ok.tolist() == [True] and p.errors == [None]
    got = p[0]
    out = cli("predict", "--input", str(ROOT / "examples" / "group.json"), "--json", "--service", daemon.service)
    assert out.returncode == 0, out.stderr
    want = json.loads(out.stdout)
    assert got.keys() == want.keys()
    for key in ("stream_id", "target_id", "status", "model_version", "sample_period_s"):
        assert got[key] == want[key], key
    np.testing.assert_allclose(np.array(got["lateral"]), np.array(want["lateral"]), atol=1e-6)
    mu = lambda d: np.array([[s["mu"] for s in d["fused"]]])  # noqa: E731
    np.testing.assert_allclose(mu(got), mu(want), atol=1e-4)
    assert [m["lateral"] for m in got["modes"]][:3] == ["keep", "keep", "keep"]


def test_numpy_arrays_round_trip_and_shapes(daemon, example_group):
    groups = lanecast.Groups.from_dicts(example_group)
    states = groups.states()
    assert states.shape == (1, 16, 9, 4) and states.dtype == np.float32
    assert np.isnan(states[0, :, 5]).all()  # the right slot is empty in the example
    client = lanecast.Client(daemon.service)
    by_dict = client.predict(groups)
    # The same history given as arrays (float64, a batch of three) gives the same answer.
    batch = np.repeat(states.astype(np.float64), 3, axis=0)
    sizes = np.full((3, 9), 4.6)
    by_array = client.predict(
        lanecast.Groups.from_arrays(
            batch,
            lengths=sizes,
            widths=np.full((3, 9), 1.8),
            classes=np.zeros((3, 9), dtype=np.int64),
            node_ids=np.array([groups.node_ids[0]] * 3),
            stream_ids=[1, 1, 1],
            sequences=[0, 1, 2],
        )
    )
    assert by_array.fused.shape == (3, 25, 5)
    assert by_array.modes.shape == (3, 9, 25, 5)
    assert by_array.lateral.shape == (3, 25, 3) and by_array.longitudinal.shape == (3, 25, 3)
    assert by_array.mode_probability.shape == (3, 9)
    assert by_array.sequence.tolist() == [0, 1, 2]
    np.testing.assert_allclose(by_array.lateral.sum(axis=-1), 1.0, atol=1e-4)
    np.testing.assert_allclose(by_array.mode_probability.sum(axis=-1), 1.0, atol=1e-4)
    assert np.isfinite(by_array.fused).all()
    # Vehicle sizes differ from the example's (4.6 x 1.8 everywhere), so compare the target's
    # end point loosely and the model version exactly.
    assert (by_array.model_version == by_dict.model_version[0]).all()
    assert by_array.fused[0, -1, 0] > 50.0  # 28 m/s for 5 s


def test_a_bad_group_is_rejected_alone_with_its_reason(daemon, example_group):
    states = lanecast.Groups.from_dicts(example_group).states()
    bad = states.copy()
    bad[0, 4, 0, 2] = np.nan  # the target's vx at step 4: present, but not a number
    groups = lanecast.Groups.from_dicts(example_group) + lanecast.Groups.from_arrays(bad)
    p = lanecast.Client(daemon.service).predict(groups)
    assert p.ok.tolist() == [True, False]
    assert p.status.tolist() == [0, 1]
    assert p.errors[1] == "invalid: non-finite number at step 4, node 0"
    assert np.isnan(p.fused[1]).all() and np.isfinite(p.fused[0]).all()
    assert p[1]["status"] == p.errors[1]


def test_the_frame_builder_makes_groups_the_daemon_accepts(daemon):
    fb = lanecast.FrameBuilder()
    ids = np.array([1, 2, 3])
    lanes = np.array([1, 1, 0])
    for k in range(20):  # the 16 steps sent and the 4 their first velocity is estimated from
        x = 28.0 * 0.2 * (k - 4)
        positions = np.array([[x, -3.5], [x + 30.0, -3.5], [x - 20.0, 0.0]])
        fb.push_tick(0.2 * (k + 1), ids, positions, lanes, classes=[0, 1, 0])
    assert fb.is_full and len(fb) == 16
    assert fb.assign_slots(1) == [1, 0, 2, 0, 0, 0, 3, 0, 0]
    assert fb.assign_slots(99) is None
    groups = fb.build([1, 2], stream_id=5, sequence=9)
    p = lanecast.Client(daemon.service).predict(groups)
    assert p.ok.all(), p.errors
    assert p.target_id.tolist() == [1, 2] and p.stream_id.tolist() == [5, 5]
    with pytest.raises(lanecast.GroupError, match="target 99 is not in the current tick"):
        fb.build([99])


def test_bad_input_raises_group_error_naming_the_field(example_group):
    nan = copy.deepcopy(example_group)
    nan["nodes"][0]["states"][4][2] = float("nan")
    with pytest.raises(lanecast.GroupError, match="give null for a step"):
        lanecast.Groups.from_dicts([example_group, nan])
    bad = copy.deepcopy(example_group)
    bad["nodes"][1]["slot"] = "behind"
    with pytest.raises(lanecast.GroupError, match='unknown slot "behind"'):
        lanecast.Groups.from_dicts(bad)
    with pytest.raises(lanecast.GroupError, match=r"states has shape \(2, 16, 8, 4\)"):
        lanecast.Groups.from_arrays(np.zeros((2, 16, 8, 4)))
    with pytest.raises(lanecast.GroupError, match=r"lengths has shape \(2, 3\)"):
        lanecast.Groups.from_arrays(np.zeros((2, 16, 9, 4)), lengths=np.ones((2, 3)))
    with pytest.raises(ValueError):  # GroupError is a ValueError too
        lanecast.Groups.from_arrays(np.zeros((16, 9, 4)), classes=np.full((1, 9), 7))


def test_errors_are_exceptions_with_the_cli_messages(daemon):
    nobody = unique_service("nobody")
    with pytest.raises(lanecast.NoDaemonError) as err:
        lanecast.Client(nobody)
    assert f"no lanecastd serves '{nobody}' (start it with `lanecastd --service {nobody}`)" in str(err.value)
    assert isinstance(err.value, ConnectionError)
    out = cli("predict", "--input", str(ROOT / "examples" / "group.json"), "--service", nobody)
    assert out.returncode != 0 and str(err.value) in out.stderr
    with pytest.raises(lanecast.NoDaemonError):
        lanecast.status(nobody, timeout_s=0.2)
    client = lanecast.Client(daemon.service, max_groups=2)
    with pytest.raises(lanecast.BadRequestError, match="3 groups in one request; this client allows 1 to 2"):
        client.predict(np.zeros((3, 16, 9, 4)))


def test_status_is_the_stats_json(daemon):
    s = lanecast.status(daemon.service)
    out = cli("stats", "--json", "--service", daemon.service)
    assert out.returncode == 0, out.stderr
    want = json.loads(out.stdout)
    assert s.keys() == want.keys()
    assert s["pid"] == want["pid"] == daemon.process.pid
    assert s["model_version"] == want["model_version"] and s["protocol_version"] == lanecast.PROTOCOL_VERSION


def test_a_stopped_daemon_is_not_answering_not_unserved():
    d = Daemon(unique_service("stopped"))
    try:
        d.process.send_signal(signal.SIGSTOP)
        with pytest.raises(lanecast.DaemonTimeoutError, match="did not answer within"):
            lanecast.status(d.service, timeout_s=1.5)
        probe = cli("probe", "--service", d.service, "--timeout-ms", "1500")
        assert probe.returncode == 4, probe.stdout + probe.stderr
        assert probe.stdout.startswith("not answering:")
    finally:
        d.process.send_signal(signal.SIGCONT)
    assert lanecast.status(d.service, timeout_s=10.0)["pid"] == d.process.pid  # answering again
    d.stop()
    probe = cli("probe", "--service", d.service, "--timeout-ms", "500")
    assert probe.returncode == 3, probe.stdout + probe.stderr


def test_reload_swaps_good_weights_and_reports_bad_ones(example_group, tmp_path):
    weights = tmp_path / "w.safetensors"
    shutil.copy(ROOT / "weights" / "default.safetensors", weights)
    d = Daemon(unique_service("reload"), "--weights", str(weights))
    try:
        before = lanecast.status(d.service)["model_version"]
        assert lanecast.reload(d.service) == before  # the same file: the same version
        weights.write_bytes(b"not a safetensors file")
        with pytest.raises(lanecast.ReloadError, match="the old model keeps serving"):
            lanecast.reload(d.service)
        s = lanecast.status(d.service)
        assert (s["reloads"], s["reload_failures"], s["model_version"]) == (1, 1, before)
        p = lanecast.Client(d.service).predict(example_group)
        assert p.ok.all() and p.model_version[0] == int(before, 16)
    finally:
        d.stop()


def test_the_readme_example_plots_the_modes(daemon, tmp_path):
    pytest.importorskip("matplotlib")
    out = tmp_path / "modes.png"
    script = ROOT / "python" / "examples" / "plot_modes.py"
    run = subprocess.run(
        [sys.executable, str(script), "--service", daemon.service, "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
