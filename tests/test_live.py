"""The live view (`avtflock run --live`): a WebSocket client of this test, speaking the Foxglove
protocol itself (``websockets``: advertise, subscribe, binary message-data frames), receives
the run as it is computed, and what it receives is the run's time series and the MCAP
export's messages."""

from __future__ import annotations

import asyncio
import json
import math
import os
import socket
import struct
import subprocess
import sys
import threading
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from helpers import SRC, invoke, one_error_line

pytest.importorskip("foxglove")
websockets = pytest.importorskip("websockets")

from avtflock.io import export, live  # noqa: E402
from avtflock.io.config import load_scenario  # noqa: E402
from avtflock.sim.engine import simulate  # noqa: E402

#: The subprotocol of the Foxglove SDK's server (the successor of foxglove.websocket.v1, the
#: same messages under a new name; foxglove-sdk 0.30 accepts only this one).
SUBPROTOCOL = "foxglove.sdk.v1"
OP_MESSAGE_DATA, OP_TIME = 0x01, 0x02

SHORT = ["--set", "simulation.duration=20", "--set", "simulation.settle_time=5"]
TINY = ["--set", "simulation.duration=2", "--set", "simulation.settle_time=1"]


@pytest.fixture(scope="module")
def scenario():
    """20 s of `paper`: robot 6 never has GPS (estimate, ranges), the others always."""
    return load_scenario("paper", {"simulation.duration": 20.0, "simulation.settle_time": 5.0})


class Client:
    """A Foxglove WebSocket client on its own thread: it subscribes to every channel the
    server advertises (at once, and later ones as they come) and records every frame."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.channels: dict[int, dict] = {}  # channel id → its advertisement
        self.messages: dict[str, list[tuple[int, bytes, float]]] = defaultdict(list)
        self.times: list[int] = []
        self.server_info: dict = {}
        self.subprotocol: str | None = None
        self._subs: dict[int, str] = {}  # subscription id → topic
        self.thread = threading.Thread(target=lambda: asyncio.run(self._main()), daemon=True)
        self.thread.start()

    async def _main(self) -> None:
        url = f"ws://127.0.0.1:{self.port}"
        async with websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None) as ws:
            self.subprotocol = ws.subprotocol
            try:
                async for frame in ws:
                    if isinstance(frame, str):
                        await self._control(ws, json.loads(frame))
                    elif frame[0] == OP_MESSAGE_DATA:
                        sub, ts = struct.unpack_from("<IQ", frame, 1)
                        self.messages[self._subs[sub]].append((ts, frame[13:], time.monotonic()))
                    elif frame[0] == OP_TIME:
                        self.times.append(struct.unpack_from("<Q", frame, 1)[0])
            except websockets.ConnectionClosed:
                pass  # the server stopped at the end of the run

    async def _control(self, ws, msg: dict) -> None:
        if msg["op"] == "serverInfo":
            self.server_info = msg
        elif msg["op"] == "advertise":
            for ch in msg["channels"]:
                self.channels[ch["id"]] = ch
            await self._subscribe(ws, [ch["id"] for ch in msg["channels"]])
        elif msg["op"] == "status" and msg["message"].startswith("Unknown channel ID"):
            # the SDK can refuse a subscription sent the instant a channel is advertised
            # mid-run (a race the Foxglove app, subscribing later, does not meet): retry
            await asyncio.sleep(0.02)
            await self._subscribe(ws, [int(msg["message"].rsplit(":", 1)[1])])

    async def _subscribe(self, ws, channel_ids: list[int]) -> None:
        subscriptions = []
        for cid in channel_ids:
            sub = len(self._subs) + 1
            self._subs[sub] = self.channels[cid]["topic"]
            subscriptions.append({"id": sub, "channelId": cid})
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))

    def join(self) -> None:
        self.thread.join(timeout=20)
        assert not self.thread.is_alive(), "the client did not see the server stop"


def _serve(scenario, speed):
    """run_live on a free port with a client subscribed before the first step."""
    view = live.LiveView(scenario, port=0)
    client = Client(view.port)
    with view:
        result = live.run_live(scenario, 0, speed=speed, view=view, wait_for_client=10)
    client.join()
    return result, client


@pytest.fixture(scope="module")
def served(scenario):
    return _serve(scenario, math.inf)


def _pose(payload: bytes) -> tuple[float, float, float]:
    msg = json.loads(payload)
    p, q = msg["pose"]["position"], msg["pose"]["orientation"]
    return p["x"], p["y"], 2 * math.atan2(q["z"], q["w"])


def test_the_live_poses_are_the_runs_time_series(served, scenario):
    result, client = served
    assert client.subprotocol == SUBPROTOCOL
    assert "time" in client.server_info["capabilities"]
    ns = [round(t * 1e9) for t in result.t.tolist()]
    for i in range(result.n_robots):
        got = client.messages[f"/robot_{i + 1}/pose"]
        assert [ts for ts, _, _ in got] == ns  # every sample, stamped with simulation time
        xyt = np.array([_pose(payload) for _, payload, _ in got])
        np.testing.assert_allclose(xyt[:, :2], result.q_true[:, i], rtol=0, atol=1e-9)
        dtheta = np.angle(np.exp(1j * (xyt[:, 2] - result.theta[:, i])))
        np.testing.assert_allclose(dtheta, 0.0, atol=1e-9)
        stamps = [json.loads(p)["timestamp"] for _, p, _ in got]
        assert [s["sec"] * 10**9 + s["nsec"] for s in stamps] == ns
    assert client.times[-1] == ns[-1]  # the server's clock ends at the last sample
    # the live run is the run: the same series as simulate()
    again = simulate(scenario, seed=0)
    for key, value in again.series().items():
        np.testing.assert_array_equal(getattr(result, key), value, err_msg=key)


def test_the_live_topics_and_messages_are_the_mcap_exports(served, tmp_path):
    from mcap.reader import make_reader

    result, client = served
    path = export.export_mcap(result, tmp_path / "run.mcap")
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        mcap: dict[str, list[tuple[int, bytes]]] = defaultdict(list)
        schemas = {}
        for schema, channel, message in reader.iter_messages():
            mcap[channel.topic].append((message.log_time, message.data))
            schemas[channel.topic] = (schema.name, schema.data.decode())
    advertised = {ch["topic"]: ch for ch in client.channels.values()}
    assert set(advertised) == set(export.mcap_topics(result)) == set(mcap)
    for topic, ch in advertised.items():
        assert (ch["encoding"], ch["schemaEncoding"]) == ("json", "jsonschema"), topic
        assert (ch["schemaName"], ch["schema"]) == schemas[topic], topic
    for topic, want in mcap.items():
        got = [(ts, payload) for ts, payload, _ in client.messages[topic]]
        if topic == export.SCENE_TOPIC:  # the reference path: the scenario's, evaluated anew
            (ts, payload), ((ts_m, data),) = got[0], want  # once per subscription
            assert ts == ts_m
            a, b = json.loads(payload), json.loads(data)
            pa = a["entities"][0]["lines"][0].pop("points")
            pb = b["entities"][0]["lines"][0].pop("points")
            assert a == b
            xy = [[(p["x"], p["y"]) for p in pts] for pts in (pa, pb)]
            np.testing.assert_allclose(*xy, rtol=0, atol=1e-12)
        elif topic.endswith(("/estimate", "/ranges")):
            # advertised at its first message: the client subscribes a moment later
            assert got and got == want[len(want) - len(got) :], topic
        else:
            assert got == want, topic


def test_the_live_view_is_paced_at_the_speed(scenario, monkeypatch):
    """Sample k is published at start + t_k / speed: never early, rarely late (no client:
    one in this process would compete for the GIL and blur the clock)."""
    speed = 40.0  # 20 s of simulation in 0.5 s
    published: list[tuple[float, int, int]] = []
    publish = live.LiveView.publish

    def record(self, series, start, stop):
        published.append((time.perf_counter(), start, stop))
        publish(self, series, start, stop)

    monkeypatch.setattr(live.LiveView, "publish", record)
    result = live.run_live(scenario, 0, speed=speed, port=0)
    t = result.t
    at = np.empty(t.size)
    for wall, start, stop in published:
        at[start:stop] = wall
    assert published[0][1] == 0 and published[-1][2] == t.size
    lateness = (at - at[0]) - (t - t[0]) / speed
    assert lateness.min() > -1e-3  # never ahead of the clock
    assert np.median(lateness) < 0.01 and lateness.max() < 0.1, lateness
    assert len(published) > t.size / 4  # in many small slices, not at once


def test_a_late_subscriber_to_the_scene_receives_it(scenario):
    result = simulate(scenario, seed=0)
    with live.LiveView(scenario, port=0) as view:
        view.begin(result.series())  # /scene published before anyone listens
        client = Client(view.port)
        assert view.wait_for_subscriber(10)
        deadline = time.monotonic() + 10
        while not client.messages[export.SCENE_TOPIC] and time.monotonic() < deadline:
            time.sleep(0.01)
        view.publish(result.series(), 0, 3)
        time.sleep(0.2)
    client.join()
    ((ts, payload, _),) = client.messages[export.SCENE_TOPIC]
    assert ts == 0 and json.loads(payload)["entities"][0]["id"] == "arena"
    assert len(client.messages["/robot_1/pose"]) == 3


def test_without_a_client_nothing_is_built(scenario, monkeypatch):
    built = []
    monkeypatch.setattr(live.SampleMessages, "pose", lambda *a: built.append(a))
    result = live.run_live(scenario, 0, speed="unlimited", port=0)
    assert result.t.size and not built


def test_speed_is_a_positive_number_or_unlimited():
    assert live.parse_speed("inf") == live.parse_speed(" Unlimited ") == math.inf
    assert live.parse_speed("2.5") == 2.5
    for bad in ("0", "-1", "nan", "fast", ""):
        with pytest.raises(live.LiveViewError, match="--speed"):
            live.parse_speed(bad)


# --- the command line ------------------------------------------------------------------


def test_a_bad_speed_or_a_live_option_without_live_is_one_line(tmp_path):
    out = str(tmp_path / "run")
    line = one_error_line(invoke("run", "--live", "--speed", "0", "--out", out, *SHORT))
    assert "--speed '0': must be a number > 0" in line
    line = one_error_line(invoke("run", "--live", "--speed", "fast", "--out", out, *SHORT))
    assert "inf / unlimited" in line
    line = one_error_line(invoke("run", "--speed", "2", "--out", out, *SHORT))
    assert "--speed: only with --live" in line
    res = invoke("run", "--live", "--port", "70000", "--out", out, *SHORT)  # click's range check
    assert res.exit_code == 2 and "'--port'" in res.output and "65535" in res.output
    assert not Path(out).exists()


def test_run_live_writes_the_run_directory_and_prints_the_url(tmp_path):
    res = invoke(
        "run", *TINY, "--live", "--port", "0", "--speed", "inf", "--no-plots",
        "--out", str(tmp_path / "live"),
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    first = res.stdout.splitlines()[0]
    assert first.startswith("Live view on ws://127.0.0.1:") and "(unlimited speed)" in first
    assert "open in Foxglove: https://app.foxglove.dev?ds=foxglove-websocket&ds.url=ws" in first
    assert (tmp_path / "live" / "timeseries.npz").is_file()
    assert (tmp_path / "live" / "report.html").is_file()


def test_a_plain_run_imports_no_foxglove_and_a_port_in_use_is_one_line_exit_2(tmp_path):
    """In one fresh process (the start-up is most of the time): a run without --live, then
    `avtflock run --live` on a port in use, through the real entry point."""
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        code = (
            "import sys; from typer.testing import CliRunner; from avtflock.cli import app, main\n"
            f"res = CliRunner().invoke(app, ['run', *{TINY!r}, '--no-plots', "
            f"'--out', {str(tmp_path / 'plain')!r}])\n"
            "assert res.exit_code == 0, res.output\n"
            "print('foxglove' in sys.modules, 'avtflock.io.live' in sys.modules, flush=True)\n"
            f"sys.argv = ['avtflock', 'run', *{TINY!r}, '--live', '--port', '{port}', "
            f"'--out', {str(tmp_path / 'live')!r}]\n"
            "main()"
        )
        env = {**os.environ, "PYTHONPATH": str(SRC), "COLUMNS": "200"}
        proc = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300
        )
    assert proc.stdout.split() == ["False", "False"], proc.stdout + proc.stderr
    assert (tmp_path / "plain" / "timeseries.npz").is_file()
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert f"port {port} is in use on 127.0.0.1" in lines[0] and "--port" in lines[0]
    assert not (tmp_path / "live").exists()
