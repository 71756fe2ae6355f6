"""The video of a run: frame subsampling, GPS states, events, MP4/GIF files, CLI errors."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from helpers import invoke, one_error_line, small_swarm

from avtflock.io.config import load_scenario
from avtflock.io.rundir import save_run
from avtflock.sim.engine import simulate
from avtflock.viz import animate as anim
from avtflock.viz import animation_frame as frame

DURATION = 20.0


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """20 s of the paper scenario: robot 6 never has GPS, robot 3 loses it at 10 s, the
    reference switches to a goal at 15 s."""
    sc = load_scenario(
        "paper",
        {
            "simulation.duration": DURATION,
            "simulation.settle_time": 5.0,
            "sensors.gps.lost_at": {"3": 10.0},
            "reference.segments": [
                {
                    "kind": "circle",
                    "start": 0.0,
                    "center": [0.0, 0.0],
                    "radius": 4.0,
                    "period": 400.0,
                },
                {"kind": "point", "start": 15.0, "position": [3.0, 2.0]},
            ],
        },
    )
    out = tmp_path_factory.mktemp("animrun")
    save_run(simulate(sc, seed=1), out)
    return out


@pytest.fixture(scope="module")
def result(run_dir):
    from avtflock.io.rundir import load_run

    return load_run(run_dir)


_cli = invoke
_one_error_line = one_error_line


def _mp4_frames(path: Path) -> int:
    import imageio_ffmpeg

    n, _ = imageio_ffmpeg.count_frames_and_secs(str(path))
    return n


# --- frame selection, states, events -------------------------------------------------------


@pytest.mark.parametrize(
    ("fps", "speed", "expected"),
    [(20, 20, 21), (10, 20, 11), (20, 10, 41), (20, 200, 3), (25, 7, 72)],
)
def test_frame_count_is_duration_times_fps_over_speed_plus_one(fps, speed, expected):
    t = np.round(np.arange(0, 201) * 0.1, 10)  # 0 … 20 s every 0.1 s
    idx = anim.frame_indices(t, fps, speed)
    assert idx.size == expected == int(np.floor(20.0 * fps / speed + 1e-9)) + 1
    # Each frame shows the sample nearest to its time, in order, starting at the first.
    tf = anim.frame_times(t, fps, speed)
    assert idx[0] == 0
    assert np.all(np.diff(idx) >= 0)
    np.testing.assert_array_less(np.abs(t[idx] - tf), 0.05 + 1e-9)


def test_slow_motion_repeats_samples():
    t = np.arange(0, 11) * 0.1
    idx = anim.frame_indices(t, fps=20, speed=0.5)  # 0.025 s of simulation per frame
    assert idx.size == 41
    assert np.array_equal(np.unique(idx), np.arange(11))


@pytest.mark.parametrize(
    ("fps", "speed", "fmt", "needle"),
    [
        (0, 20, None, "--fps"),
        (-1, 20, None, "--fps"),
        (float("nan"), 20, None, "--fps"),
        (500, 20, None, "--fps"),
        (20, 0, None, "--speed"),
        (20, float("inf"), None, "--speed"),
        (20, 20, "avi", "--format"),
    ],
)
def test_check_options_rejects(fps, speed, fmt, needle):
    with pytest.raises(anim.AnimationError, match=needle):
        anim.check_options(fps, speed, fmt)


def test_video_format_from_suffix_and_option():
    assert anim.video_format(None, None) == "mp4"
    assert anim.video_format(Path("a.GIF"), None) == "gif"
    assert anim.video_format(Path("a"), "gif") == "gif"
    with pytest.raises(anim.AnimationError, match="unknown video format"):
        anim.video_format(Path("a.webm"), None)
    with pytest.raises(anim.AnimationError, match="ends in .gif"):
        anim.video_format(Path("a.gif"), "mp4")


def test_gps_states_distinguish_never_and_lost():
    gps = np.array(
        [[True, False, False], [True, False, True], [False, False, True], [True, True, False]]
    )
    s = frame.gps_states(gps)
    g, nv, lo = frame.STATE_GPS, frame.STATE_NEVER, frame.STATE_LOST
    assert s.tolist() == [[g, nv, nv], [g, nv, g], [lo, nv, g], [g, g, lo]]


def test_events_are_gps_losses_and_goal_switches(result):
    events = frame.run_events(result)
    kinds = [(e.kind, e.robot) for e in events]
    assert kinds == [("gps_lost", 2), ("goal_switch", None)]
    assert events[0].t == pytest.approx(10.0, abs=0.11)
    assert events[0].text == "robot 3 loses GPS"
    assert events[1].t == 15.0
    assert "(3, 2)" in events[1].text


def test_frame_draws_event_text_clock_and_one_marker_per_robot(result):
    frames = anim.frame_indices(result.t, 20, 10)  # a frame every 0.5 s
    scene = frame.Scene(result, frames, 20.0, 50.0)
    try:
        f = int(np.argmin(np.abs(result.t[frames] - 15.5)))
        scene.draw(f)
        assert scene.clock.get_text() == "t = 15.5 s"
        assert scene.banner.get_visible() and "(3, 2)" in scene.banner.get_text()
        assert "robot 3 loses GPS" in scene.event_log.get_text()
        for view in scene.views:
            assert len(view["robots"].get_offsets()) == result.n_robots
            # robots 3 and 6 have no GPS at 15.5 s: two estimates, two error segments
            assert len(view["belief"].get_offsets()) == 2
            assert len(view["errs"].get_segments()) == 2
        k = frames[f]
        d = np.linalg.norm(result.q_true[k, :, None] - result.q_true[k, None], axis=-1)
        n_links = int(np.triu(d < result.scenario.flocking.r, 1).sum())
        assert len(scene.views[0]["links"].get_segments()) == n_links
        scene.draw(0)
        assert not scene.banner.get_visible()
        assert scene.event_log.get_text() == "—"
    finally:
        scene.close()


# --- files ---------------------------------------------------------------------------------


def test_cli_default_mp4_has_expected_frames(run_dir):
    res = _cli("animate", str(run_dir))
    assert res.exit_code == 0, res.output
    path = run_dir / "animation.mp4"
    assert path.is_file()
    assert "21 frames" in res.output
    assert _mp4_frames(path) == 21  # 20 s · 20 fps / 20× + 1


def test_mp4_speed_option_changes_frame_count(result, tmp_path):
    info = anim.animate(result, tmp_path / "slow.mp4", fps=20, speed=10)
    assert info.n_frames == 41
    assert info.size == (1280, 720)
    assert _mp4_frames(tmp_path / "slow.mp4") == 41
    assert not list(tmp_path.glob(".*"))  # no temporary file left


def test_cli_gif_has_expected_frames_and_delay(run_dir, tmp_path):
    from PIL import Image

    out = tmp_path / "v.gif"
    res = _cli("animate", str(run_dir), "--format", "gif", "--fps", "10", "--out", str(out))
    assert res.exit_code == 0, res.output
    with Image.open(out) as im:
        assert im.n_frames == 11  # 20 s · 10 fps / 20× + 1
        assert im.size == (800, 450)
        assert im.info["duration"] == 100
        im.seek(10)
        colours = im.convert("RGB").getcolors(maxcolors=1 << 16)
        assert colours is not None and len(colours) > 20


def test_save_frame_png(result, tmp_path):
    from PIL import Image

    path = anim.save_frame(result, tmp_path / "f.png", t=12.0)
    with Image.open(path) as im:
        assert im.size == (1280, 720)
        assert len(im.convert("RGB").getcolors(maxcolors=1 << 20)) > 50


# --- CLI errors ----------------------------------------------------------------------------


def _other_version(run_dir: Path, dest: Path) -> Path:
    shutil.copytree(run_dir, dest)
    with np.load(dest / "timeseries.npz") as data:
        arrays = {k: data[k] for k in data.files}
    arrays["format_version"] = np.array(99)
    with open(dest / "timeseries.npz", "wb") as fh:
        np.savez_compressed(fh, **arrays)
    return dest


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--fps", "0"], "--fps"),
        (["--speed", "-2"], "--speed"),
        (["--format", "avi"], "--format 'avi'"),
        (["--out", "x.webm"], "unknown video format"),
        (["--out", "x.gif", "--format", "mp4"], "ends in .gif"),
    ],
)
def test_cli_bad_options_exit_2_with_one_line(run_dir, args, needle):
    line = _one_error_line(_cli("animate", str(run_dir), *args))
    assert needle in line


def test_cli_missing_or_other_version_run_dir(run_dir, tmp_path):
    assert "no such run directory" in _one_error_line(_cli("animate", str(tmp_path / "nope")))
    old = _other_version(run_dir, tmp_path / "old")
    assert "format version 99" in _one_error_line(_cli("animate", str(old)))


# --- large swarms --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def swarm_result():
    """300 robots (above DETAIL_MAX_ROBOTS) for 4 s, recorded every 0.1 s."""
    return small_swarm(2, simulation__duration=4.0, simulation__record_dt=0.1)


@pytest.mark.parametrize("n_robots", [70, 300])
def test_links_of_a_cell_list_swarm_are_every_close_pair(swarm_result, n_robots):
    # 70 robots: k-d tree links, full detail; 300: dots, no links drawn
    import dataclasses

    res = swarm_result
    keep = slice(0, n_robots)
    small = dataclasses.replace(
        res,
        scenario=dataclasses.replace(
            res.scenario, robots=dataclasses.replace(res.scenario.robots, count=n_robots)
        ),
        **{
            k: getattr(res, k)[:, keep]
            for k in ("q_true", "theta", "q_belief", "gps", "mode", "command", "inputs")
        },
        range_measured=res.range_measured[:, keep],
        range_filtered=res.range_filtered[:, keep],
    )
    scene = frame.Scene(small, np.arange(3), 20.0, 40.0)
    try:
        scene.draw(1)
        q = small.q_true[1]
        d = np.linalg.norm(q[:, None] - q[None], axis=-1)
        n_links = int(np.triu(d < res.scenario.flocking.r, 1).sum())
        links = scene.views[0]["links"].get_segments()
        assert len(links) == (n_links if n_robots <= frame.DETAIL_MAX_ROBOTS else 0)
        assert len(scene.views[0]["robots"].get_offsets()) == n_robots
        assert len(scene.trails.get_segments()) == min(n_robots, frame.DETAIL_MAX_ROBOTS)
    finally:
        scene.close()


def test_large_swarm_frames_are_dots_and_fast(swarm_result):
    import time

    frames = anim.frame_indices(swarm_result.t, 20, 20)
    scene = frame.Scene(swarm_result, frames, 20.0, 50.0)
    try:
        assert not scene.detail
        scene.draw(0)
        start = time.perf_counter()
        for f in range(1, frames.size):
            scene.draw(f)
        per_frame = (time.perf_counter() - start) / max(1, frames.size - 1)
        for view in scene.views:
            assert len(view["robots"].get_paths()) == 1  # one dot shape for every robot
            assert len(view["robots"].get_offsets()) == swarm_result.n_robots
            assert len(view["links"].get_segments()) == 0
        labels = [t.get_text() for t in scene.fig.legends[0].get_texts()]
        assert not any(t.startswith("neighbours") for t in labels)
        assert "last 40 s (200 of 300 robots)" in labels
        assert per_frame < 2.0  # ≈ 0.1 s on an idle machine
    finally:
        scene.close()
