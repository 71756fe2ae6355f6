"""The on-board robot (:mod:`avtflock.onboard.robot`, issue 14): six :class:`Robot` objects fed
with the simulator's own readings reproduce :func:`avtflock.simulate`.

The readings are those of the run itself: each robot's GPS fix (its recorded belief while it
has GPS: ``q_belief[k, i]`` where ``gps[k, i]``), its ranges (``range_measured[k, i, j]``, NaN:
no reading) to the GPS robots at their fixes, its odometry (the simulator's counter-based
reading of the inputs it applied at the step before,
:func:`avtflock.sensing.ranging.odometry_reading`) and its true heading. The robots step as the
simulator does: all localise, then each commands on the others' broadcasts. Their inputs
(v, ω), beliefs, commands and modes match the recorded ones to 1e-9 at every step.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
from functools import cache
from pathlib import Path

import numpy as np
import pytest

import avtflock
from avtflock.estimation.registry import ESTIMATOR_KINDS
from avtflock.onboard.records import kernel_records
from avtflock.onboard.robot import MODE_DEAD_RECKONING, MODE_GPS, Broadcast, Robot
from avtflock.sensing.noise import stream_key
from avtflock.sensing.ranging import odometry_reading
from avtflock.sim.engine import scenario_records

ROOT = Path(__file__).resolve().parents[1]
DT = 0.02  # the paper's step
STEPS = 2000  # 40 s
SHORT = 400  # 8 s: the other estimators and settings
SEED = 0
TOL = 1e-9


@cache
def _run(kind: str, steps: int = STEPS, name: str = "paper", extra: tuple = ()):
    """``name`` run for ``steps`` steps, every step recorded, robot 3 losing GPS half way (so
    that robot 6, without GPS, and robot 3 both estimate): (scenario, result)."""
    duration = steps * DT
    overrides = {
        "simulation.duration": duration,
        "simulation.dt": DT,
        "simulation.record_dt": DT,
        "simulation.settle_time": duration / 4,
        "sensors.gps.lost_at": {3: duration / 2},
        "estimator.kind": kind,
        **dict(extra),
    }
    scenario = avtflock.load_scenario(name, overrides)
    return scenario, avtflock.simulate(scenario, seed=SEED, metrics=False)


def _replay(scenario, result, heading_known: bool = True) -> dict[str, float]:
    """Step six Robots on the run's readings, synchronously; the largest differences from
    the run's series."""
    n = scenario.robots.count
    sr = kernel_records(scenario).sensors
    key = np.uint64(stream_key(SEED))
    robots = [
        Robot(i, scenario, position=result.q_true[0, i], heading=float(result.theta[0, i]))
        for i in range(n)
    ]
    cooperative = kernel_records(scenario).estimator.ranges_to_estimates
    out = {"inputs": 0.0, "belief": 0.0, "command": 0.0, "heading": 0.0, "mode": 0}
    for k in range(result.t.size):
        t = k * scenario.simulation.dt
        if k > 0:  # the priors first: the cooperative estimator ranges to the others' priors
            for i, robot in enumerate(robots):
                v, w = result.inputs[k - 1, i]
                robot.predict(t, odometry_reading(key, k - 1, i, v, w, sr))
        for i, robot in enumerate(robots):
            ranges = []
            for j in range(n):
                if j == i:
                    continue
                if result.gps[k, j]:  # an anchor: its fix (with or without a reading)
                    ranges.append((j, result.range_measured[k, i, j], result.q_belief[k, j], None))
                elif cooperative and not math.isnan(result.range_measured[k, i, j]):
                    position, covariance = robots[j].prior
                    ranges.append((j, result.range_measured[k, i, j], position, covariance))
            robot.localise(
                t,
                gps=result.q_belief[k, i] if result.gps[k, i] else None,
                ranges=ranges,
                heading=float(result.theta[k, i]) if heading_known else None,
            )
        heard = [robot.broadcast() for robot in robots]
        for i, robot in enumerate(robots):
            v, w = robot.command([b for b in heard if b.id != i])
            out["inputs"] = max(out["inputs"], *np.abs(np.array([v, w]) - result.inputs[k, i]))
            out["belief"] = max(out["belief"], *np.abs(robot.position - result.q_belief[k, i]))
            out["command"] = max(
                out["command"], *np.abs(robot.command_velocity - result.command[k, i])
            )
            if result.theta_belief is not None:
                out["heading"] = max(out["heading"], abs(robot.heading - result.theta_belief[k, i]))
            out["mode"] += robot.mode != result.mode[k, i]
    return out


def _assert_matches(diff: dict[str, float]) -> None:
    assert diff["mode"] == 0, diff
    for name in ("inputs", "belief", "command", "heading"):
        assert diff[name] <= TOL, (name, diff)


@pytest.mark.parametrize("kind", ["avt", "raw", "kf", "ekf"])
def test_six_robots_reproduce_simulate_over_2000_steps(kind):
    scenario, result = _run(kind)
    assert result.t.size == STEPS + 1
    # both estimate: robot 6 from the start, robot 3 after losing GPS; neither only by DR
    assert not result.gps[:, 5].any() and result.gps[0, 2] and not result.gps[-1, 2]
    assert (result.mode[:, [2, 5]] == 1).sum() > STEPS
    diff = _replay(scenario, result)
    print(kind, diff)
    _assert_matches(diff)


OTHER_KINDS = [k for k in ESTIMATOR_KINDS if k not in ("avt", "raw", "kf", "ekf")]


@pytest.mark.parametrize("kind", OTHER_KINDS)
def test_every_other_estimator_too(kind):
    _assert_matches(_replay(*_run(kind, SHORT)))


VARIANTS = {
    # robots steer and dead-reckon with their own heading belief
    "estimated-heading": ("avt", "paper", (("sensors.odometry.heading", "estimated"),), False),
    "pose-ekf-no-compass": (
        "pose-ekf", "paper", (("sensors.odometry.heading", "estimated"),), False,
    ),
    # readings dropped and at 10 Hz: range channels hold their value between readings (avt),
    # dead reckoning fills in (raw)
    "dropout-and-rate": (
        "avt", "paper", (("sensors.range.dropout", 0.3), ("sensors.range.rate_hz", 10.0)), True,
    ),
    "dropout-and-rate-raw": (
        "raw", "paper", (("sensors.range.dropout", 0.3), ("sensors.range.rate_hz", 10.0)), True,
    ),
    "round-robin-huber-bias": (
        "avt", "paper", (("sensors.range.schedule", "round-robin"), ("estimator.refine", "huber"),
                         ("estimator.range_bias", True)), True,
    ),
    "safety-filter": ("avt", "paper-safe", (), True),
    "safety-covariance-margin": ("ekf", "paper-safe", (("safety.margin", "covariance"),), True),
    "safety-crlb-margin": ("avt", "paper-safe", (("safety.margin", "covariance"),), True),
    "olfati-saber": ("avt", "paper", (("flocking.controller", "olfati-saber"),), True),
    "gps-noise-rk4": (
        "ekf", "paper", (("sensors.gps.noise_std", 0.02), ("robots.integrator", "rk4")), True,
    ),
}  # fmt: skip


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_other_settings_too(variant):
    kind, name, extra, heading_known = VARIANTS[variant]
    scenario, result = _run(kind, SHORT, name, extra)
    _assert_matches(_replay(scenario, result, heading_known=heading_known))
    if variant == "dropout-and-rate":  # steps without a reading, estimated all the same
        silent = np.isnan(result.range_measured[:, 5]).all(axis=1)
        assert silent.sum() > SHORT / 2 and (result.mode[silent, 5] == 1).all()
    if variant == "dropout-and-rate-raw":
        assert (result.mode[:, 5] == MODE_DEAD_RECKONING).sum() > SHORT / 2
    if variant.startswith("safety"):
        assert (result.safety_status > 0).any()


def test_the_simulator_takes_its_records_from_the_onboard_layer():
    scenario = avtflock.load_scenario("paper-safe")
    loop, onboard = scenario_records(scenario), kernel_records(scenario)
    assert loop._fields == onboard._fields
    for a, b in zip(loop, onboard, strict=True):
        assert a.tobytes() == b.tobytes() if isinstance(a, np.ndarray) else a == b


def test_the_robot_does_not_import_the_simulator():
    code = (
        "import sys, avtflock.onboard.robot as r; "
        "assert not [m for m in sys.modules if m.startswith('avtflock.sim')], 'sim imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=300)


def _readme_block() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("\n## The on-board robot\n", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 1
    return blocks[0]


def test_the_readme_loop_runs(capsys):
    exec(compile(_readme_block(), "README.md (The on-board robot)", "exec"), {})
    out = capsys.readouterr().out
    assert "mode 1" in out, out
    believed, true = re.findall(r"(-?\d+\.\d+), (-?\d+\.\d+) m", out)
    assert math.dist(map(float, believed), map(float, true)) < 0.1, out


# ---------------------------------------------------------------------- the API and its checks


@pytest.fixture(scope="module")
def paper():
    return avtflock.load_scenario("paper")


def _robot(paper, kind=None, robot_id=5):
    scenario = paper
    if kind is not None:
        scenario = avtflock.load_scenario("paper", {"estimator.kind": kind})
    return Robot(robot_id, scenario, position=(4.0, 0.0), heading=0.0)


ANCHORS = [(0, 0.5, (4.4, 0.3), None), (1, 0.5, (4.4, -0.3), None), (2, 0.4, (3.6, 0.0), None)]


def test_a_step_by_hand(paper):
    robot = _robot(paper)
    assert robot.localise(0.0, ranges=ANCHORS, heading=0.0) == pytest.approx((4.0, 0.0))
    assert robot.mode == 1
    b = robot.broadcast()
    assert b.id == 5 and not b.gps and b.covariance is None and b.velocity == (0.0, 0.0)
    v, w = robot.command([Broadcast(0, (4.4, 0.3)), Broadcast(1, (4.4, -0.3))])
    assert (v, w) == robot.inputs and math.isfinite(v) and math.isfinite(w)
    assert robot.broadcast().velocity == robot.command_velocity
    # next step: GPS back; the readings are not used then
    robot.localise(0.02, gps=(4.01, 0.0), ranges=ANCHORS, odometry=(v, w), heading=0.0)
    assert robot.position == (4.01, 0.0) and robot.mode == MODE_GPS and robot.broadcast().gps
    # without anchors: the dead-reckoned prior
    robot.update(0.04, odometry=(0.1, 0.0), heading=0.0)
    assert robot.mode == MODE_DEAD_RECKONING
    assert robot.position == pytest.approx((4.01 + 0.02 * 0.1, 0.0))


def test_a_channel_without_a_reading_holds_its_value(paper):
    robot = _robot(paper)
    robot.localise(0.0, ranges=ANCHORS, heading=0.0)
    first = robot.position
    held = [(j, None, p, None) for j, _, p, _ in ANCHORS]  # positions heard, no reading
    robot.localise(0.02, ranges=held, odometry=(0.0, 0.0), heading=0.0)
    assert robot.mode == 1 and robot.position == first
    robot.localise(1.5, ranges=held, odometry=(0.0, 0.0), heading=0.0)  # > reset_after
    assert robot.mode == MODE_DEAD_RECKONING


def test_no_heading_steers_with_its_belief(paper):
    robot = _robot(paper)
    robot.localise(0.0, ranges=ANCHORS, heading=0.3)
    robot.command()
    robot.localise(0.02, ranges=ANCHORS, odometry=(0.1, 1.0))
    assert robot.heading == pytest.approx(0.3 + 0.02 * 1.0)


def test_estimators_of_every_level_report_covariance(paper):
    for kind, has in (("avt", False), ("ekf", True), ("pose-ekf", True)):
        robot = _robot(paper, kind)
        robot.localise(0.0, ranges=ANCHORS, heading=0.0)
        assert (robot.covariance is not None) == has, kind
        assert (robot.broadcast().covariance is not None) == has, kind
    robot = _robot(paper, "ekf")
    robot.localise(0.0, ranges=ANCHORS, heading=0.0)
    robot.predict(0.02, (0.1, 0.0))
    position, covariance = robot.prior
    assert position == pytest.approx((4.0 + 0.02 * 0.1, 0.0), abs=0.05) and covariance[0] > 0


BAD_LOCALISE = [
    ({"t": float("nan")}, "t"),
    ({"t": "0"}, "t"),
    ({"gps": (1.0,)}, "gps"),
    ({"gps": (1.0, float("nan"))}, "gps"),
    ({"gps": [[1.0, 2.0]]}, "gps"),
    ({"ranges": [(0, 1.0, (0.0, 0.0))]}, r"ranges\[0\]"),
    ({"ranges": [(9, 1.0, (0.0, 0.0), None)]}, "unknown peer 9"),
    ({"ranges": [(5, 1.0, (0.0, 0.0), None)]}, "own id"),
    ({"ranges": [(1.5, 1.0, (0.0, 0.0), None)]}, "peer"),
    ({"ranges": [(0, 1.0, (0.0, 0.0), None), (0, 2.0, (0.0, 0.0), None)]}, "twice"),
    ({"ranges": [(0, -1.0, (0.0, 0.0), None)]}, "range"),
    ({"ranges": [(0, float("inf"), (0.0, 0.0), None)]}, "range"),
    ({"ranges": [(0, 1.0, (0.0, float("nan")), None)]}, "position"),
    ({"ranges": [(0, 1.0, (0.0, 0.0), (1.0, 0.0))]}, "covariance"),
    ({"ranges": [(0, 1.0, (0.0, 0.0), [[1.0, 0.5], [0.0, 1.0]])]}, "symmetric"),
    ({"ranges": [(0, 1.0, (0.0, 0.0), (-1.0, 0.0, 1.0))]}, "covariance"),
    ({"heading": float("inf")}, "heading"),
    ({"odometry": (0.0, 0.0)}, "odometry"),
]


@pytest.mark.parametrize(("kwargs", "match"), BAD_LOCALISE, ids=lambda x: str(x)[:40])
def test_bad_readings_are_refused_naming_the_argument(paper, kwargs, match):
    robot = _robot(paper)
    args = {"t": 0.0, **kwargs}
    with pytest.raises(ValueError, match=match):
        robot.localise(**args)
    robot.localise(0.0, ranges=ANCHORS, heading=0.0)  # nothing was changed by the refusal


def test_bad_steps_are_refused(paper):
    robot = _robot(paper)
    with pytest.raises(ValueError, match="localise first"):
        robot.command()
    robot.localise(0.0, ranges=ANCHORS, heading=0.0)
    with pytest.raises(ValueError, match="t: must be later"):
        robot.localise(0.0, ranges=ANCHORS, odometry=(0.0, 0.0), heading=0.0)
    with pytest.raises(ValueError, match="odometry"):
        robot.localise(0.02, ranges=ANCHORS, heading=0.0)
    with pytest.raises(ValueError, match="odometry"):
        robot.localise(0.02, odometry=(0.0,), heading=0.0)
    robot.command()
    with pytest.raises(ValueError, match="already commanded"):
        robot.command()


BAD_NEIGHBOURS = [
    ([Broadcast(7, (0.0, 0.0))], "unknown peer 7"),
    ([Broadcast(5, (0.0, 0.0))], "own id"),
    ([Broadcast(0, (0.0, 0.0)), Broadcast(0, (1.0, 0.0))], "twice"),
    ([Broadcast(0, (0.0, float("nan")))], r"neighbours\[0\] position"),
    ([Broadcast(0, (0.0, 0.0), velocity=(1.0,))], "velocity"),
    ([Broadcast(0, (0.0, 0.0), sigma=-1.0)], "sigma"),
    ([Broadcast(0, (0.0, 0.0), covariance=(1.0, 2.0))], "covariance"),
    ([(0,)], r"neighbours\[0\]"),
    (["robot 0"], r"neighbours\[0\]"),
]


@pytest.mark.parametrize(("neighbours", "match"), BAD_NEIGHBOURS, ids=lambda x: str(x)[:40])
def test_bad_broadcasts_are_refused_naming_the_argument(paper, neighbours, match):
    robot = _robot(paper)
    robot.localise(0.0, ranges=ANCHORS, heading=0.0)
    with pytest.raises(ValueError, match=match):
        robot.command(neighbours)
    robot.command([tuple(Broadcast(0, (4.4, 0.3)))])  # a plain tuple of its fields will do


def test_bad_construction_is_refused(paper):
    with pytest.raises(ValueError, match="robot_id"):
        Robot(6, paper, position=(0.0, 0.0), heading=0.0)
    with pytest.raises(ValueError, match="robot_id"):
        Robot(True, paper, position=(0.0, 0.0), heading=0.0)
    with pytest.raises(ValueError, match="position"):
        Robot(0, paper, position=(0.0, 0.0, 0.0), heading=0.0)
    with pytest.raises(ValueError, match="heading"):
        Robot(0, paper, position=(0.0, 0.0), heading=float("nan"))
    with pytest.raises(ValueError, match="reference"):
        robot = Robot(0, paper, position=(0.0, 0.0), heading=0.0)
        robot.localise(0.0, heading=0.0)
        robot.command(reference=((0.0, 0.0),))
