"""The HTML report of a run: page building blocks, content, CLI, and a real headless browser.

The browser tests drive Debian's ``chromium`` (``apt-get install -y chromium``) through
playwright, offline: every request that is not a ``file:`` URL is aborted and counted.
"""

from __future__ import annotations

import io
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from helpers import invoke, one_error_line, small_swarm

from avtflock.io.config import load_scenario
from avtflock.io.rundir import load_run, save_run
from avtflock.sim.engine import simulate
from avtflock.sim.metrics import METRIC_MEANINGS
from avtflock.viz import html_blocks, report, trajectory_view
from avtflock.viz.run_figures import FIGURE_FILES, save_figures

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]


def _run(tmp_path_factory, name: str, overrides: dict, figures: bool = True) -> Path:
    out = tmp_path_factory.mktemp(name)
    result = simulate(load_scenario("paper", overrides), seed=3)
    save_run(result, out)
    if figures:
        save_figures(result, out)
    return out


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """12 s of the paper scenario with figures and report; robot 3 loses GPS at 6 s."""
    d = _run(
        tmp_path_factory,
        "reprun",
        {
            "simulation.duration": 12.0,
            "simulation.settle_time": 2.0,
            "sensors.gps.lost_at": {"3": 6.0},
        },
    )
    report.write_report(load_run(d), d)
    return d


@pytest.fixture(scope="module")
def plain_run_dir(tmp_path_factory) -> Path:
    """Every robot has GPS, no obstacle, no figures in the directory."""
    d = _run(
        tmp_path_factory,
        "repplain",
        {
            "simulation.duration": 3.0,
            "simulation.settle_time": 1.0,
            "sensors.gps.never": [],
            "sensors.gps.lost_at": {},
            "obstacles.circles": [],
        },
        figures=False,
    )
    report.write_report(load_run(d), d)
    return d


_cli = invoke
_one_error_line = one_error_line


# --- building blocks -----------------------------------------------------------------------


def test_html_page_from_title_and_sections():
    page = html_blocks.html_page(
        "A <b> & c", [("Part one", "<p id='x'>body</p>"), ("Part one", "<i>two</i>")]
    )
    assert page.startswith("<!DOCTYPE html>")
    assert "<title>A &lt;b&gt; &amp; c</title>" in page
    assert "<p id='x'>body</p>" in page and "<i>two</i>" in page
    ids = re.findall(r'<section id="([^"]+)"', page)
    assert len(ids) == 2 and len(set(ids)) == 2
    for i in ids:
        assert f'href="#{i}"' in page
    assert "<script" not in page  # no plotly unless asked for
    assert "Plotly" in html_blocks.html_page("t", [], plotly=True)


def test_table_and_values():
    t = html_blocks.table_html([["a", "1"]], ["k", "v"], classes=["", "value"], table_id="tt")
    assert t.startswith('<table id="tt">') and '<td class="value">1</td>' in t
    assert report.format_value({"3": 0.123456, "6": None}) == "robot 3: 0.1235, robot 6: —"
    assert report.format_value(None) == "—" and report.format_value(2) == "2"


def test_every_metric_key_has_a_meaning(run_dir):
    metrics = load_run(run_dir).metrics
    measured = [k for k in metrics if k not in report.RUN_KEYS]
    assert measured and all(k in METRIC_MEANINGS for k in measured)
    for label, meaning in METRIC_MEANINGS.values():
        assert label and meaning.endswith(".") and meaning.count(". ") == 0  # one sentence


# --- the page ------------------------------------------------------------------------------


def test_report_is_self_contained(run_dir):
    page = (run_dir / "report.html").read_text()
    assert "Plotly.newPlot" in page
    assert "<script src" not in page  # plotly.js inline
    # nothing fetched from the network: no external src/href outside the scripts
    html_only = re.sub(r"<script>.*?</script>", "", page, flags=re.S)
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", html_only)
    images = re.findall(r'<img alt="[^"]*" src="data:image/png;base64,[A-Za-z0-9+/=]+"', page)
    assert len(images) == len(FIGURE_FILES) == html_only.count("<img")
    assert html_blocks.escape((run_dir / "scenario.toml").read_text()) in page  # the full TOML
    assert "[sensors.gps]" in page
    for key in ("position_rmse_m", "lattice_deviation", "connected_fraction"):
        assert key in page
    assert "robot 3 loses GPS" in page


def test_report_without_gps_denied_robot_or_obstacles(plain_run_dir):
    page = (plain_run_dir / "report.html").read_text()
    # figures are drawn for the page when the run directory has none, and not saved there
    assert len(re.findall(r'<img alt="[^"]*" src="data:image/png;base64,', page)) == len(
        FIGURE_FILES
    )
    assert not any((plain_run_dir / f).exists() for f in FIGURE_FILES)
    assert "never have GPS</td><td>none" in page
    fig = trajectory_view.trajectory_figure(load_run(plain_run_dir))
    assert all(len(fr.data[3].x) == 0 for fr in fig.frames)  # no estimate to draw


def test_trajectory_figure_frames_follow_the_run(run_dir):
    result = load_run(run_dir)
    fig = trajectory_view.trajectory_figure(result, max_frames=50)
    assert len(fig.frames) == 50
    assert len(fig.layout.sliders[0].steps) == 50
    idx = np.linspace(0, result.t.size - 1, 50).round().astype(int)
    for fr, k in zip(fig.frames, idx, strict=True):
        np.testing.assert_allclose(fr.data[2].x, result.q_true[k, :, 0], atol=1e-4)
        assert fr.name == f"{result.t[k]:.1f}"
    assert len(trajectory_view.trajectory_figure(result).frames) <= trajectory_view.MAX_FRAMES


def test_run_command_writes_and_lists_report(tmp_path):
    out = tmp_path / "run"
    res = _cli(
        "run",
        "paper",
        "--out",
        str(out),
        "--set",
        "simulation.duration=3",
        "--set",
        "simulation.settle_time=1",
    )
    assert res.exit_code == 0, res.output
    assert (out / "report.html").is_file()
    assert "report.html" in res.output


def test_report_command(run_dir, tmp_path):
    target = tmp_path / "r.html"
    res = _cli("report", str(run_dir), "--out", str(target))
    assert res.exit_code == 0, res.output
    assert target.stat().st_size > 1_000_000  # plotly.js inline
    assert "no such run directory" in _one_error_line(_cli("report", str(tmp_path / "nope")))
    old = tmp_path / "old"
    shutil.copytree(run_dir, old)
    (old / "scenario.toml").unlink()
    assert "missing scenario.toml" in _one_error_line(_cli("report", str(old)))
    with np.load(run_dir / "timeseries.npz") as data:
        arrays = {k: data[k] for k in data.files}
    arrays["format_version"] = np.array(5)
    shutil.copy(run_dir / "scenario.toml", old / "scenario.toml")
    with open(old / "timeseries.npz", "wb") as fh:
        np.savez_compressed(fh, **arrays)
    assert "format version 5" in _one_error_line(_cli("report", str(old)))


# --- in a real browser ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def browser():
    if not CHROMIUM.exists():
        pytest.skip("chromium is not installed (/usr/bin/chromium; apt-get install -y chromium)")
    sync_api = pytest.importorskip(
        "playwright.sync_api", reason="playwright is not installed (pip install playwright)"
    )
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        yield b
        b.close()


def _open(browser, path: Path):
    """A page showing ``path`` offline; returns (page, console errors, blocked requests)."""
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    errors: list[str] = []
    blocked: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(f"pageerror: {e}"))

    def route(r):
        if r.request.url.startswith(("file:", "data:")):
            r.continue_()
        else:
            blocked.append(r.request.url)
            r.abort()

    page.route("**/*", route)
    page.goto(path.resolve().as_uri())
    page.wait_for_function(
        f"() => {{ const g = document.getElementById('{report.PLOT_DIV_ID}');"
        " return g && g.data && g._fullLayout && g._transitionData"
        " && g._transitionData._frames.length > 0; }"
    )
    return page, errors, blocked


@pytest.fixture(scope="module")
def report_page(browser, run_dir):
    """The run's report open in the browser (parsing plotly.js takes seconds: open it once)."""
    page, errors, blocked = _open(browser, run_dir / "report.html")
    yield page, errors, blocked
    page.close()


_ROBOTS_X = f"document.getElementById('{report.PLOT_DIV_ID}').data[2].x"
# The transforms of the robots' SVG markers (trace 2; d3 binds each trace's data to its <g>).
_ROBOT_MARKERS = f"""() => {{
  const g = Array.from(document.querySelectorAll('#{report.PLOT_DIV_ID} .scatterlayer .trace'))
    .find(el => el.__data__ && el.__data__[0] && el.__data__[0].trace.index === 2);
  return Array.from(g.querySelectorAll('path.point')).map(p => p.getAttribute('transform'));
}}"""


def test_browser_loads_page_with_metrics_and_no_errors(report_page, run_dir):
    page, errors, blocked = report_page
    table = page.locator("table#metrics")
    assert table.is_visible()
    n_rows = table.locator("tbody tr").count()
    assert n_rows == sum(k not in report.RUN_KEYS for k in load_run(run_dir).metrics)
    assert "position RMSE while GPS-denied" in table.inner_text()
    assert page.locator("figure img").count() == len(FIGURE_FILES)
    widths = page.eval_on_selector_all("figure img", "els => els.map(e => e.naturalWidth)")
    assert all(w > 100 for w in widths)  # every embedded PNG decoded
    assert page.locator("#scenario-toml").inner_text().startswith("name = ")
    page.wait_for_timeout(200)
    assert errors == [] and blocked == []


def test_browser_time_slider_moves_the_robots(report_page, run_dir):
    page, errors, _ = report_page
    result = load_run(run_dir)
    fig = trajectory_view.trajectory_figure(result)
    frames_idx = [int(np.argmin(np.abs(result.t - float(fr.name)))) for fr in fig.frames]
    before = page.evaluate(_ROBOTS_X)
    np.testing.assert_allclose(before, result.q_true[0, :, 0], atol=1e-4)
    dom_before = page.evaluate(_ROBOT_MARKERS)
    assert len(dom_before) == result.n_robots
    rail = page.locator(f"#{report.PLOT_DIV_ID} .slider-rail-rect")
    rail.scroll_into_view_if_needed()
    box = rail.bounding_box()
    page.mouse.click(box["x"] + 0.7 * box["width"], box["y"] + box["height"] / 2)
    page.wait_for_function(f"() => {_ROBOTS_X}[0] !== {before[0]}")
    active = page.evaluate(
        f"document.getElementById('{report.PLOT_DIV_ID}').layout.sliders[0].active"
    )
    assert active > 0
    after = page.evaluate(_ROBOTS_X)
    np.testing.assert_allclose(after, result.q_true[frames_idx[active], :, 0], atol=1e-4)
    assert not np.allclose(after, before)
    # the robots' SVG markers moved as well
    dom_after = page.evaluate(_ROBOT_MARKERS)
    assert len(dom_after) == result.n_robots and dom_after != dom_before
    assert errors == []


def test_browser_screenshot_is_not_blank(report_page):
    from PIL import Image

    page, errors, _ = report_page
    png = page.locator(f"#{report.PLOT_DIV_ID}").screenshot()
    with Image.open(io.BytesIO(png)) as im:
        colours = im.convert("RGB").getcolors(maxcolors=1 << 20)
        assert im.size[0] > 600
    assert colours is not None and len(colours) > 100
    full = page.screenshot(full_page=True)
    with Image.open(io.BytesIO(full)) as im:
        assert im.size[1] > 3000  # summary, metrics, view, five figures, TOML
    assert errors == []


def test_browser_page_without_gps_denied_robot_or_obstacles(browser, plain_run_dir):
    page, errors, blocked = _open(browser, plain_run_dir / "report.html")
    try:
        assert page.locator("table#metrics").is_visible()
        n_points = page.evaluate(f"document.getElementById('{report.PLOT_DIV_ID}').data[3].x")
        assert n_points == []
        page.wait_for_timeout(200)
        assert errors == [] and blocked == []
    finally:
        page.close()


# --- large swarms ----------------------------------------------------------------------------


def _embedded(page: str, call: str):
    """The first JSON argument after ``call`` + the plot's id in the page's script."""
    import json

    at = page.index(call)
    at = page.index(report.PLOT_DIV_ID, at) + len(report.PLOT_DIV_ID) + 1  # past the quote
    at = page.index(",", at) + 1
    while page[at].isspace():
        at += 1
    value, _ = json.JSONDecoder().raw_decode(page, at)
    return value


@pytest.fixture(scope="module")
def swarm_report(tmp_path_factory):
    """300 robots (cell lists) recorded at every step for 2 s: 101 samples; its report page
    (no figures) and the progress calls made while writing it."""
    result = small_swarm(
        5,
        simulation__duration=2.0,
        simulation__record_dt=0.02,
        sensors__gps__loss_window=[0.2, 1.8],
        sensors__gps__loss_fraction=0.2,
    )
    out = tmp_path_factory.mktemp("swarmrep")
    calls: list[tuple[int, int]] = []
    path = report.write_report(
        result, out, figures=False, progress=lambda k, n: calls.append((k, n))
    )
    return result, path, calls


def test_large_swarm_report_is_decimated_and_says_so(swarm_report):
    result, path, _ = swarm_report
    page = path.read_text()
    assert result.n_robots == 300 and result.t.size == 101
    frames = _embedded(page, "Plotly.addFrames(")
    n_frames = (
        trajectory_view.MAX_VIEW_POINTS // trajectory_view.MAX_VIEW_ROBOTS
    )  # 75 < 101 samples
    assert len(frames) == n_frames
    shown = [len(fr["data"][2]["x"]) for fr in frames]
    assert shown == [trajectory_view.MAX_VIEW_ROBOTS] * n_frames
    assert sum(shown) <= trajectory_view.MAX_VIEW_POINTS
    robots, idx = trajectory_view.view_sampling(result)
    np.testing.assert_allclose(frames[-1]["data"][2]["x"], result.q_true[-1, robots, 0], atol=1e-4)
    assert len(frames[0]["data"][2]["hovertext"]) == trajectory_view.MAX_VIEW_ROBOTS
    data = _embedded(page, "Plotly.newPlot(")
    (paths,) = [tr for tr in data if tr.get("name", "").startswith("true paths")]
    assert (
        sum(v is None for v in paths["x"]) == trajectory_view.MAX_VIEW_ROBOTS
    )  # one gap per robot
    assert len(paths["x"]) <= trajectory_view.MAX_PATH_POINTS + trajectory_view.MAX_VIEW_ROBOTS
    note = re.search(r"<p id='view-note'><b>([^<]*)</b>", page).group(1)
    assert note.startswith(
        "Showing 200 of 300 robots (about every 2nd id) at 75 of 101 recorded samples "
        "(evenly spaced samples), to keep this page small (and no neighbour links);"
    )
    assert all(fr["data"][0]["x"] == [] for fr in frames)  # links of a subset would mislead
    assert path.stat().st_size < 7e6  # plotly.js alone is ≈ 4.6 MB


def test_write_report_calls_progress(swarm_report, plain_run_dir, tmp_path):
    _, _, calls = swarm_report
    total = trajectory_view.MAX_VIEW_POINTS // trajectory_view.MAX_VIEW_ROBOTS  # one tick per frame
    assert calls == [(k, total) for k in range(1, total + 1)]
    # figures missing from the run directory are drawn first: five more ticks
    seen: list[tuple[int, int]] = []
    result = load_run(plain_run_dir)
    report.write_report(
        result, plain_run_dir, tmp_path / "r.html", progress=lambda *a: seen.append(a)
    )
    n_frames = trajectory_view.view_sampling(result)[1].size
    assert seen == [(k, 5 + n_frames) for k in range(1, 6 + n_frames)]


def test_small_runs_show_everything(run_dir):
    result = load_run(run_dir)  # 6 robots, 121 samples
    robots, frames = trajectory_view.view_sampling(result)
    assert robots.size == result.n_robots and frames.size == result.t.size
    assert trajectory_view.view_note(result, robots, frames) == ""
    assert "view-note" not in (run_dir / "report.html").read_text()
    _, fewer = trajectory_view.view_sampling(result, max_frames=50)  # a long run's slider
    assert trajectory_view.view_note(result, robots, fewer) == (
        "Showing all 6 robots at 50 of 121 recorded samples (about every 2nd sample), to keep "
        "this page small; every robot and sample is in timeseries.npz (avtflock export writes "
        "them as CSV)."
    )


def test_long_lists_are_summarised():
    per_robot = {str(i): 0.01 * i for i in range(1, 41)}
    text = report.format_value(per_robot)
    assert text.startswith("robot 1: 0.01, robot 2: 0.02")
    assert "robot 30: 0.3, … (40 robots in all; median 0.205, max 0.4;" in text
    assert "robot 31" not in text
    assert report._ids(range(40)).endswith("29, 30, … (40 robots)")
    assert report._ids([]) == "none"


def test_browser_large_swarm_page(browser, swarm_report):
    _, path, _ = swarm_report
    page, errors, blocked = _open(browser, path)
    try:
        assert len(page.evaluate(_ROBOTS_X)) == trajectory_view.MAX_VIEW_ROBOTS
        assert len(page.evaluate(_ROBOT_MARKERS)) == trajectory_view.MAX_VIEW_ROBOTS
        assert "Showing 200 of 300 robots" in page.locator("#view-note").inner_text()
        page.wait_for_timeout(200)
        assert errors == [] and blocked == []
    finally:
        page.close()
