"""Live view: a run served over the Foxglove WebSocket protocol while it is computed.

``avtflock run … --live [--speed X]`` (or :func:`run_live`) starts the WebSocket server of
the Foxglove SDK (``foxglove-sdk``, the optional extra ``live``; imported only here, when a
live view starts), prints the URL that opens it in Foxglove, and steps the run
(:class:`~avtflock.sim.engine.Simulation`), publishing each recorded sample as it is computed.

What is published is what the MCAP export writes (:mod:`avtflock.io.export`, whose module
docstring lists the topics): the same topics, JSON schemas and messages, built by the same
code (:class:`~avtflock.io.export.SampleMessages`, :func:`~avtflock.io.export.scene_msg`).
Message timestamps (log time) are the simulation time, round(t · 10⁹) ns, and the server
advertises the ``time`` capability and broadcasts the simulation time after each slice, so
Foxglove's clock follows the simulation, not the wall clock (Foxglove's convention for
simulated time). ``/scene`` (its one message, stamped t0) is latched: it is sent whenever a
client subscribes to it, however late.
``/robot_<id>/estimate`` and ``/robot_<id>/ranges`` are advertised at the first sample that
has such a message, so that by the end the topics are exactly those of the MCAP file (which
has them only for robots that lack GPS at some sample, or measured a range).

Pacing: the sample at simulation time t is published at wall time start + (t − t₀) / speed
(``speed = inf``: as soon as it is computed, no sleeping). The run is stepped in slices of
one recorded sample or about 20 ms of computation, whichever is longer (at a finite speed,
at most about 20 ms × speed of simulated time), and kept a little ahead of the clock.

Without a client, publishing costs next to nothing: the server's listener keeps the set of
channels someone subscribed to (and each channel's ``has_sinks()`` confirms it), so a slice
with no subscriber builds no message; it only checks for new topics and broadcasts the time.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from avtflock.errors import InputError
from avtflock.io._foxglove import (
    MESSAGE_ENCODING,
    REFERENCE_TOPIC,
    ROBOT_KINDS,
    SCENE_TOPIC,
    SCHEMA_ENCODING,
    SampleMessages,
    _ns,
    robot_topic,
    scene_msg,
    schema_data,
    topic_schema,
)

if TYPE_CHECKING:
    from avtflock.sim.results import SimulationResult
    from avtflock.sim.scenario import Scenario

#: Foxglove's default WebSocket port, and the default address: this machine only.
DEFAULT_PORT, DEFAULT_HOST = 8765, "127.0.0.1"
#: Wall time of computation per slice of steps, s.
SLICE_S = 0.02
#: After the last sample, how long a subscribed client is given to receive what is queued, s.
LINGER_S = 0.5
#: Words for ``speed = inf`` (no pacing).
UNLIMITED = ("inf", "infinity", "unlimited", "max")

_KIND_ORDER = {kind: n for n, kind in enumerate(ROBOT_KINDS)}


def backlog_size(n_robots: int) -> int:
    """Messages the server queues per client before it drops the oldest (the SDK's default is
    1 024): room for 64 samples of every topic of ``n_robots`` robots (4 per robot and 2),
    at least 4 096 and at most 131 072, so that a slice published at once is not cut."""
    return int(min(1 << 17, max(1 << 12, 64 * (4 * n_robots + 2))))


class LiveViewError(InputError):
    """A live view that cannot be started: a bad --speed, a port that cannot be bound, no
    foxglove-sdk package."""


class LivePortError(LiveViewError):
    """The live view's port is in use (or the address cannot be served)."""


def parse_speed(value: str | float) -> float:
    """``--speed``: a number > 0 (× real time) or one of :data:`UNLIMITED` (``math.inf``)."""
    text = str(value).strip().lower()
    speed = math.inf if text in UNLIMITED else None
    if speed is None:
        try:
            speed = float(text)
        except ValueError:
            speed = math.nan
    if not speed > 0:  # NaN too
        raise LiveViewError(
            f"--speed {value!r}: must be a number > 0 (times real time, e.g. 1 or 10) or "
            "inf / unlimited (as fast as computed)"
        )
    return speed


def speed_text(speed: float) -> str:
    """``speed`` as said to the user: ``10× real time`` or ``unlimited speed``."""
    return "unlimited speed" if math.isinf(speed) else f"{speed:g}× real time"


class _Listener:
    """The server's callbacks (called on its thread): which channels have subscribers."""

    def __init__(self, view: LiveView) -> None:
        self.view = view

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self.view._subscribed(channel.id, +1)

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        self.view._subscribed(channel.id, -1)


class LiveView:
    """The Foxglove WebSocket server of one run of ``scenario``, and its channels.

    The topics every sample has (``/scene``, ``/reference``, each robot's ``pose`` and
    ``gps``) are advertised from the start: they are created before the server starts, so a
    client that connects gets them with its first advertisement. Serving starts at
    construction (``port`` 0: any free port; :attr:`port` is the one bound) and stops at
    :meth:`close` (or at the end of a ``with`` block). :meth:`begin` publishes ``/scene``;
    :meth:`publish` publishes recorded samples (advertising the other topics as they first
    have a message).

    Raises
    ------
    LivePortError
        The port is in use, or ``host:port`` cannot be served (one line).
    """

    def __init__(
        self,
        scenario: Scenario,
        *,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        name: str = "avtflock",
    ) -> None:
        try:
            import foxglove
            from foxglove.websocket import Capability
        except ImportError:
            raise LiveViewError(
                'the live view needs the foxglove-sdk package: pip install "avtflock[live]"'
            ) from None

        self._foxglove = foxglove
        self._scenario = scenario
        self._context = foxglove.Context()  # this run's channels only, not the global ones
        self._lock = threading.Lock()
        self._subscriptions: dict[int, int] = {}  # channel id → subscriptions
        self._changed = True  # subscriptions or channels changed since _active was built
        self._active_list: list[tuple[Any, str, int]] = []
        self._channels: dict[str, Any] = {}  # topic → foxglove.Channel
        self._schemas: dict[str, Any] = {}  # name → foxglove.Schema
        self._by_id: dict[int, tuple[Any, str, int]] = {}  # id → (channel, kind, robot)
        self._scene: tuple[bytes, int] | None = None
        n = scenario.robots.count
        self._estimate = np.zeros(n, dtype=bool)  # robots with an /estimate topic
        self._ranges = np.zeros(n, dtype=bool)  # robots with a /ranges topic
        self._last_publish = -math.inf
        self._channel(SCENE_TOPIC, "scene", -1)
        self._channel(REFERENCE_TOPIC, "reference", -1)
        for i in range(n):
            self._channel(robot_topic(i + 1, "pose"), "pose", i)
            self._channel(robot_topic(i + 1, "gps"), "gps", i)
        try:
            self._server = foxglove.start_server(
                name=name,
                host=host,
                port=port,
                capabilities=[Capability.Time],
                server_listener=_Listener(self),
                context=self._context,
                message_backlog_size=backlog_size(n),
            )
        except RuntimeError as exc:  # the SDK's FoxgloveError: "Failed to bind port: …"
            reason = str(exc).split("Failed to bind port:", 1)[-1].strip()
            if "in use" in reason.lower():
                raise LivePortError(
                    f"live view: port {port} is in use on {host} (another live view or "
                    "server); choose another port (--port), or 0 for any free one"
                ) from None
            raise LivePortError(f"live view: cannot serve on {host}:{port}: {reason}") from None
        self.host = host
        self.port: int = self._server.port
        #: The Foxglove app URL that opens this server as a data source.
        self.url: str = self._server.app_url() or self.ws_url

    @property
    def ws_url(self) -> str:
        """The server's own address, ``ws://host:port``."""
        return f"ws://{self.host}:{self.port}"

    def __enter__(self) -> LiveView:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        self.close(linger=exc_type is None)

    # --- subscriptions (the listener's thread) --------------------------------------------

    def _subscribed(self, channel_id: int, change: int) -> None:
        with self._lock:
            count = self._subscriptions.get(channel_id, 0) + change
            if count > 0:
                self._subscriptions[channel_id] = count
            else:
                self._subscriptions.pop(channel_id, None)
            self._changed = True
            entry = self._by_id.get(channel_id)
        if change > 0 and entry is not None and entry[1] == "scene":
            self._send_scene(entry[0])

    def _send_scene(self, channel: Any) -> None:
        """``/scene`` is latched: its message goes to every new subscriber (and to the
        others again: a SceneUpdate of the same entity replaces it). Never logged under
        the lock (the SDK's thread may be waiting for it in a callback)."""
        if self._scene is not None:
            channel.log(self._scene[0], log_time=self._scene[1])

    @property
    def subscribed(self) -> bool:
        """Whether any client subscribed to any topic."""
        return bool(self._subscriptions)

    def wait_for_subscriber(self, timeout: float, settle: float = 0.2) -> bool:
        """Wait up to ``timeout`` s for a client to subscribe to a topic, then until its
        subscriptions have not changed for ``settle`` s (a client subscribes to its topics
        one by one); whether one did."""
        end = time.monotonic() + timeout
        while not self._subscriptions and time.monotonic() < end:
            time.sleep(0.01)
        seen, quiet_since = dict(self._subscriptions), time.monotonic()
        while self._subscriptions and time.monotonic() < min(end, quiet_since + settle):
            time.sleep(0.01)
            if self._subscriptions != seen:
                seen, quiet_since = dict(self._subscriptions), time.monotonic()
        return bool(self._subscriptions)

    def _active(self) -> list[tuple[Any, str, int]]:
        """(channel, kind, robot index) of the channels with a subscriber, in the order the
        MCAP file writes their messages at a sample: /reference, then by robot and kind."""
        with self._lock:
            if self._changed:
                entries = [self._by_id[c] for c in self._subscriptions if c in self._by_id]
                self._active_list = sorted(
                    (e for e in entries if e[1] != "scene"),
                    key=lambda e: (e[2], _KIND_ORDER.get(e[1], -1)),
                )
                self._changed = False
            active = self._active_list
        return [e for e in active if e[0].has_sinks()]

    # --- channels and messages --------------------------------------------------------------

    def _channel(self, topic: str, kind: str, robot: int) -> None:
        name = topic_schema(topic)
        schema = self._schemas.get(name)
        if schema is None:
            schema = self._schemas[name] = self._foxglove.Schema(
                name=name, encoding=SCHEMA_ENCODING, data=schema_data(name)
            )
        channel = self._foxglove.Channel(
            topic, schema=schema, message_encoding=MESSAGE_ENCODING, context=self._context
        )
        self._channels[topic] = channel
        with self._lock:
            self._by_id[channel.id()] = (channel, kind, robot)
            self._changed = True
            early = channel.id() in self._subscriptions  # subscribed before it was listed
        if early and kind == "scene":
            self._send_scene(channel)

    @property
    def topics(self) -> list[str]:
        """The topics advertised so far."""
        return list(self._channels)

    def begin(self, series: Mapping[str, np.ndarray]) -> None:
        """Publish ``/scene`` (stamped t0; sent again to each later subscriber) for the run
        whose series these are: its reference path is the scenario's reference at the
        run's sample times ``series["t"]``, all known before the run."""
        t = np.asarray(series["t"])
        if not t.size:
            return
        ns = _ns(float(t[0]))
        q_ref, _ = self._scenario.reference.evaluate_many(t)
        self._scene = (scene_msg(self._scenario.obstacles, q_ref, ns), ns)
        self._send_scene(self._channels[SCENE_TOPIC])

    def _advertise_new(self, series: Mapping[str, np.ndarray], start: int, stop: int) -> None:
        """Advertise the /estimate and /ranges topics that samples start … stop − 1 first
        need (a robot without GPS; a robot that measured a range)."""
        if not self._estimate.all():
            lacks = ~np.asarray(series["gps"][start:stop]).all(axis=0)
            for i in np.flatnonzero(lacks & ~self._estimate):
                self._estimate[i] = True
                self._channel(robot_topic(int(i) + 1, "estimate"), "estimate", int(i))
        meas, filt = series["range_measured"], series["range_filtered"]
        if meas.shape[-1] and not self._ranges.all():
            has = (np.isfinite(meas[start:stop]) | np.isfinite(filt[start:stop])).any(axis=(0, 2))
            for i in np.flatnonzero(has & ~self._ranges):
                self._ranges[i] = True
                self._channel(robot_topic(int(i) + 1, "ranges"), "ranges", int(i))

    def publish(self, series: Mapping[str, np.ndarray], start: int, stop: int) -> None:
        """Publish samples ``start … stop − 1`` (rows of ``series``, the arrays of
        :data:`~avtflock.sim.results.SERIES_KEYS`) in time order to the subscribed channels,
        then broadcast the last one's time."""
        if stop <= start:
            return
        self._advertise_new(series, start, stop)
        active = self._active()
        if active:  # no subscriber: no message is built
            msgs = SampleMessages(series, start, stop)
            for j, ns in enumerate(msgs.ns):
                for channel, kind, i in active:
                    data = msgs.reference(j) if kind == "reference" else msgs.build[kind](j, i)
                    if data is not None:
                        channel.log(data, log_time=ns)
            self._last_publish = time.monotonic()
        self._server.broadcast_time(_ns(float(series["t"][stop - 1])))

    def close(self, linger: bool = True) -> None:
        """Stop serving; with ``linger``, first give a subscribed client up to
        :data:`LINGER_S` after the last publication to receive what is queued."""
        try:
            if linger and self._subscriptions:
                wait = self._last_publish + LINGER_S - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
        finally:
            self._server.stop()


def stream(
    sim: Any,
    scenario: Scenario,
    view: LiveView,
    *,
    speed: float = 1.0,
    progress: Callable[[int, int], None] | None = None,
    wait_for_client: float = 0.0,
) -> None:
    """Step ``sim`` (a :class:`~avtflock.sim.engine.Simulation` of ``scenario`` at its
    start) to the end, publishing each recorded sample on ``view`` at wall time
    start + (t − t₀) / ``speed`` (module docstring).

    ``progress(step, n_steps)`` is called after every slice; ``wait_for_client`` > 0 waits
    up to that long (s) for a subscription before the first step (for tests and scripts).
    """
    clock = time.perf_counter
    dt, every, n_steps = scenario.simulation.dt, scenario.record_every, scenario.n_steps
    series = sim.series()
    t = series["t"]
    view.begin(series)
    if wait_for_client > 0:
        view.wait_for_subscriber(wait_for_client)
    unlimited = math.isinf(speed)
    # At a finite speed a slice spans at most ~SLICE_S of wall time (and one sample at least).
    cap = n_steps + 1 if unlimited else max(every, int(SLICE_S * speed / dt) // every * every)
    steps = every
    stepped = 0
    published = 0
    start: float | None = None  # wall time of sample 0
    t0 = float(t[0])
    while True:
        n_rec = sim.n_recorded
        now_sim = -math.inf if start is None else t0 + (clock() - start) * speed
        if published < n_rec:
            if start is None:
                start, now_sim = clock(), t0
            due = n_rec if unlimited else int(np.searchsorted(t[:n_rec], now_sim, "right"))
            if due > published:
                view.publish(series, published, due)
                published = due
        if sim.done:
            if published >= n_rec:
                break
        elif unlimited or published >= n_rec or float(t[n_rec - 1]) - now_sim < 2 * steps * dt:
            w0 = clock()
            sim.step(steps)
            took = clock() - w0
            stepped = min(stepped + steps, n_steps)
            if progress is not None:
                progress(stepped, n_steps)
            grow = min(4.0, SLICE_S / max(took, 1e-6))  # toward SLICE_S of computation
            steps = int(min(cap, max(every, round(steps * grow / every) * every)))
            continue
        # computed ahead (so sample 0 is out and start is set): sleep until the next sample
        # is due, at most a slice
        wait = (float(t[published]) - t0) / speed - (clock() - (start or 0.0))
        if wait > 0:
            time.sleep(min(wait, SLICE_S))


def run_live(
    scenario: Scenario,
    seed: int = 0,
    *,
    speed: float | str = 1.0,
    port: int = DEFAULT_PORT,
    host: str = DEFAULT_HOST,
    view: LiveView | None = None,
    progress: Callable[[int, int], None] | None = None,
    wait_for_client: float = 0.0,
) -> SimulationResult:
    """Run ``scenario`` with ``seed`` and serve it live (module docstring) while it runs.

    Parameters
    ----------
    speed : float or str
        Times real time (> 0); ``math.inf`` or ``"inf"`` / ``"unlimited"``: no pacing.
    port, host : int, str
        Where to serve (port 0: any free one), unless ``view`` (a started :class:`LiveView`,
        left open: the caller closes it) is given; otherwise the server is stopped at the
        end of the run.
    progress : callable(step, n_steps), optional
        Called after every slice of steps.
    wait_for_client : float
        Wait up to this long (s) for a client to subscribe before stepping.

    Returns
    -------
    SimulationResult
        The run, identical to :func:`~avtflock.sim.engine.simulate` with the same seed.
    """
    from avtflock.sim.engine import Simulation

    pace = parse_speed(speed)
    own = view is None
    if view is None:
        view = LiveView(
            scenario, host=host, port=port, name=f"avtflock {scenario.name} (seed {seed})"
        )
    finished = False
    try:
        sim = Simulation(scenario, seed=seed)
        stream(sim, scenario, view, speed=pace, progress=progress, wait_for_client=wait_for_client)
        finished = True
        return sim.result()
    finally:
        if own:
            view.close(linger=finished)
