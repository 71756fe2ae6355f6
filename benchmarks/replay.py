"""Speed of `avtflock replay`: ``python benchmarks/replay.py``.

1. The vendored libRSF log (233 readings) with every estimator that can replay a log: µs per
   reading of the compiled replay (after compilation), and the wall time of the whole
   replay of all estimators (preparing the log, replay, scoring; compilation excluded).
2. A synthetic 1-hour log of 20 robots (4 fixed anchors at the corners of 30 m × 30 m, each
   robot ranging one anchor every 0.1 s, round-robin, odometry at 10 Hz, truth): wall time
   of preparing and replaying it per estimator, as a multiple of real time (3 600 s).

Prints a Markdown table and writes ``benchmarks/replay.md`` (unless ``--no-write``).
``--quick``: a 2-minute synthetic log (the smoke test).
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

import numpy as np

import avtflock
from avtflock.experiments import replay as rp
from avtflock.io.rangelog import RangeLog, read_librsf

HERE = Path(__file__).resolve().parent
LIBRSF = HERE.parent / "tests" / "data" / "librsf-indoor-uwb" / "Indoor_UWB_Input.txt"
KINDS = ("raw", "avt", "kf", "ekf", "pose-ekf")


def synthetic_log(n_robots: int = 20, duration: float = 3600.0, rate: float = 10.0) -> RangeLog:
    """Robots on circles of 5-12 m inside a 30 m square; one range per 1/rate s, round-robin
    over 4 corner anchors; noisy ranges (σ 0.1 m, +0.1 m bias) and odometry; exact truth."""
    rng = np.random.default_rng(0)
    anchors = np.array([[0.0, 0.0], [30.0, 0.0], [30.0, 30.0], [0.0, 30.0]])
    t = np.arange(0.0, duration, 1.0 / rate)
    radius = rng.uniform(5.0, 12.0, n_robots)
    omega = rng.uniform(0.02, 0.05, n_robots) * rng.choice([-1, 1], n_robots)
    phase = rng.uniform(0, 2 * np.pi, n_robots)
    ang = phase[None, :] + omega[None, :] * t[:, None]  # (T, N)
    xy = np.stack([15 + radius * np.cos(ang), 15 + radius * np.sin(ang)], axis=-1)
    heading = ang + np.sign(omega) * np.pi / 2
    peer = (np.arange(t.size)[:, None] + np.arange(n_robots)[None, :]) % 4  # round-robin
    d = np.linalg.norm(xy - anchors[peer], axis=-1)
    z = d + 0.1 + 0.1 * rng.standard_normal(d.shape)
    tt = np.repeat(t, n_robots)
    rr = np.tile(np.arange(n_robots), t.size)
    v = np.abs(radius * omega)
    return RangeLog(
        source=f"synthetic: {n_robots} robots, {duration:g} s",
        ranges_t=tt, ranges_robot=rr, ranges_peer=100 + peer.ravel(), ranges_value=z.ravel(),
        ranges_peer_xy=anchors[peer.ravel()],
        odom_t=tt, odom_robot=rr,
        odom_v=np.tile(v, t.size) + 0.01 * rng.standard_normal(tt.size),
        odom_omega=np.tile(omega, t.size) + 0.01 * rng.standard_normal(tt.size),
        odom_heading=np.full(tt.size, np.nan),
        truth_t=tt, truth_robot=rr, truth_xy=xy.reshape(-1, 2), truth_theta=heading.ravel(),
        meta={"start": {str(i): [float(xy[0, i, 0]), float(xy[0, i, 1])] for i in range(n_robots)},
              "range_variance": 0.01},
    )  # fmt: skip


def _replay_all(log: RangeLog, kinds) -> tuple[float, dict[str, dict]]:
    """Wall time of preparing, replaying and scoring with every kind, and per-kind figures
    (each kind compiled first, outside the timing)."""
    p = rp.prepare(log)
    scenarios = {k: rp.scenario_for(log, p, k, "paper", {})[0] for k in kinds}
    for k in kinds:
        rp.replay_log(log, scenarios[k], p)  # compile / load the cache
    rows = {}
    t0 = time.perf_counter()
    p = rp.prepare(log)
    prepared = time.perf_counter() - t0
    for k in kinds:
        t1 = time.perf_counter()
        result = rp.replay_log(log, scenarios[k], p)
        score = rp.score(log, result)
        rows[k] = {
            "us_per_reading": result.us_per_reading,
            "wall_s": time.perf_counter() - t1,
            "rmse_m": score.get("position_rmse_m", float("nan")),
        }
    return prepared + sum(r["wall_s"] for r in rows.values()), rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="a 2-minute synthetic log")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore", avtflock.ScenarioWarning)
    lines = ["## libRSF Indoor_UWB (233 readings)", ""]
    total, rows = _replay_all(read_librsf(LIBRSF), rp.REPLAY_KINDS)
    lines += ["| estimator | µs / reading | RMSE (m) |", "|---|---:|---:|"]
    lines += [f"| {k} | {r['us_per_reading']:.2f} | {r['rmse_m']:.3f} |" for k, r in rows.items()]
    lines += ["", f"All {len(rows)} estimators: {total:.3f} s in all (after compilation).", ""]
    duration = 120.0 if args.quick else 3600.0
    t0 = time.perf_counter()
    log = synthetic_log(duration=duration)
    built = time.perf_counter() - t0
    total, rows = _replay_all(log, KINDS)
    lines += [
        f"## Synthetic: 20 robots, {duration:g} s, {log.ranges_t.size:,} readings "
        f"(built in {built:.1f} s)",
        "",
        "| estimator | µs / reading | replay wall (s) | × real time | RMSE (m) |",
        "|---|---:|---:|---:|---:|",
    ]
    for k, r in rows.items():
        lines.append(
            f"| {k} | {r['us_per_reading']:.2f} | {r['wall_s']:.2f} | "
            f"{duration / r['wall_s']:,.0f} | {r['rmse_m']:.3f} |"
        )
    lines += ["", f"Preparing the log and all {len(rows)} replays: {total:.1f} s.", ""]
    text = "\n".join(lines)
    print(text)
    if not args.no_write and not args.quick:
        stamp = time.strftime("%Y-%m-%d %H:%M")
        (HERE / "replay.md").write_text(f"# Replay speed ({stamp}, this machine)\n\n{text}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
