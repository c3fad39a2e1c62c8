"""A real browser renders the static HTML replay (headless Chromium, software WebGL).

Skipped when no ``chromium`` is on PATH (``apt-get install -y chromium``; ``.ci/run``
installs it). Set ``DRAKE_CRANE_SCREENSHOT_DIR`` to keep the screenshots.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from matplotlib import image as mpimg
from scipy import ndimage

from crane_test_data import make_plan, make_simulation
from drake_crane import visualization as viz
from drake_crane.scenario import load_scenario

pytestmark = pytest.mark.browser

CHROMIUM = shutil.which(os.environ.get("DRAKE_CRANE_CHROMIUM", "chromium"))
WINDOW = (1280, 800)
# Only a guard against a hung browser, not a speed claim: the pictures are taken at a fixed
# *virtual* time (--virtual-time-budget), so a slow render on a loaded machine gives the
# same picture, later.
HANG_GUARD = 600.0  # [s]


def screenshot(html: Path, png: Path, budget_ms: int = 4000, timeout: float = HANG_GUARD,
               window: tuple[int, int] = WINDOW) -> np.ndarray:
    """Render ``html`` in headless Chromium; returns the RGB image (H, W, 3) in [0, 1]."""
    profile = png.parent / f"{png.stem}-profile"
    command = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
               "--disable-background-networking", "--disable-component-update", "--disable-sync",
               "--no-first-run", "--hide-scrollbars", f"--user-data-dir={profile}",
               f"--virtual-time-budget={budget_ms}", f"--window-size={window[0]},{window[1]}",
               f"--screenshot={png}", html.resolve().as_uri()]
    try:
        result = subprocess.run(command, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"chromium hung: no picture of {html.name} after {timeout:.0f} s")
    assert png.exists(), f"chromium wrote no screenshot (exit {result.returncode}):\n{result.stderr[-2000:]}"
    keep = os.environ.get("DRAKE_CRANE_SCREENSHOT_DIR")
    if keep:
        Path(keep).mkdir(parents=True, exist_ok=True)
        shutil.copy(png, Path(keep) / png.name)
    rgb = mpimg.imread(png)[..., :3].astype(float)
    return rgb / 255.0 if rgb.max() > 1.0 else rgb


def blobs(mask: np.ndarray, width: int) -> int:
    """Pixels of ``mask`` that lie in regions at least ~``width`` px wide (not thin lines)."""
    return int(np.count_nonzero(ndimage.binary_erosion(mask, iterations=width // 2)))


def colour_masks(rgb: np.ndarray) -> dict[str, np.ndarray]:
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return {
        "payload_cm": (r > 0.55) & (g > 0.15) & (g < 0.75 * r) & (b < 0.3) & (r - b > 0.4),
        "payload_sm": (r > 0.4) & (b > 0.4) & (g < 0.3) & (np.abs(r - b) < 0.35),
        "obstacle": (b > r + 0.25) & (b > g + 0.12),
        "plan": (g > r + 0.2) & (g > b + 0.15),
        "collision": (r > 0.55) & (g < 0.25) & (b < 0.3),
    }


@pytest.fixture(scope="module")
def chromium():
    if CHROMIUM is None:
        pytest.skip("headless Chromium not found: install the Debian package with "
                    "'apt-get install -y chromium' (or set DRAKE_CRANE_CHROMIUM) to run the browser test")
    return CHROMIUM


def test_static_html_renders_the_scene(chromium, tmp_path):
    scenario = load_scenario("three_obstacles")
    plan = make_plan(scenario, lift=0.2)
    # CM is reported to hit wall_a: the samples say when; show a moment inside that interval.
    metrics = {"boxes": {"wall_a": {"payload": {"samples": 5, "first_time": 0.5},
                                    "rope": {"samples": 0, "first_time": None}}}}
    sims = {"CM": make_simulation(scenario, plan, 0.03, collisions=metrics, lift=0.2),
            "SM": make_simulation(scenario, plan, -0.03, model="SM", lift=0.2)}
    (t0, t1), = viz.sampled_collision_intervals(sims["CM"], scenario.obstacles[0])
    free, hit = tmp_path / "replay_free.html", tmp_path / "replay_collision.html"
    # No text: the legend uses the simulation colours and would pass the colour checks alone.
    viz.write_html_replay(scenario, plan, sims, free, autoplay=False, show_time=1.2, labels=False)
    viz.write_html_replay(scenario, plan, sims, hit, autoplay=False, show_time=0.5 * (t0 + t1),
                          labels=False)

    rgb = screenshot(free, tmp_path / "replay_free.png")
    assert rgb.shape[:2] == (WINDOW[1], WINDOW[0])
    assert rgb.std() > 0.05, "the page is blank"
    masks = colour_masks(rgb)
    assert blobs(masks["payload_cm"], 8) > 20, "no orange CM payload sphere in the picture"
    assert blobs(masks["payload_sm"], 8) > 20, "no magenta SM payload sphere in the picture"
    assert blobs(masks["obstacle"], 20) > 2000, "no blue obstacle boxes in the picture"
    assert np.count_nonzero(masks["plan"]) > 100, "no green planned path in the picture"
    assert blobs(masks["collision"], 10) == 0, "a box is red although nothing collides now"

    rgb = screenshot(hit, tmp_path / "replay_collision.png")
    assert blobs(colour_masks(rgb)["collision"], 10) > 2000, "wall_a did not turn red during the collision"


@pytest.mark.slow
def test_animation_plays_to_the_end(chromium, tmp_path):
    """Autoplay in the browser ends on the same picture as the static view of the last frame.

    Slow: while an animation plays, Meshcat renders every frame and headless Chromium's
    virtual time can crawl on a loaded machine (a 1280x800 render once took > 60 s).
    """
    scenario = load_scenario("hoist_over")
    plan = make_plan(scenario, duration=1.5, lift=0.3)
    sims = {"CM": make_simulation(scenario, plan, 0.01, lift=0.3, settle=0.2)}
    end = float(sims["CM"].t[-1])
    pictures = {}
    for name, options in (("played", dict(autoplay=True)),
                          ("start", dict(autoplay=False, show_time=0.0)),
                          ("end", dict(autoplay=False, show_time=end))):
        html = viz.write_html_replay(scenario, plan, sims, tmp_path / f"anim_{name}.html", **options)
        pictures[name] = screenshot(html, tmp_path / f"anim_{name}.png", budget_ms=6000,
                                    window=(640, 400))
    moved = np.abs(pictures["start"] - pictures["end"]).mean()
    assert moved > 0.002, "the crane does not move between the first and last frame"
    assert np.abs(pictures["played"] - pictures["end"]).mean() < 0.2 * moved, \
        "after playing, the animation does not show its last frame"


def test_live_view_waits_for_a_real_browser(chromium, tmp_path):
    """``simulate --meshcat`` waits (``wait_for_browser``) until a browser has the page open:
    headless Chromium opening the Meshcat URL releases it."""
    meshcat = viz.start_meshcat()
    assert not viz.wait_for_browser(meshcat, timeout=0.5)  # no browser yet
    command = [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
               "--disable-background-networking", "--disable-component-update", "--disable-sync",
               "--no-first-run", f"--user-data-dir={tmp_path / 'profile'}", "--remote-debugging-port=0",
               meshcat.web_url()]
    browser = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        assert viz.wait_for_browser(meshcat, timeout=HANG_GUARD), "the browser never connected (hang guard)"
        assert meshcat.GetNumActiveConnections() >= 1
    finally:
        browser.kill()
        browser.wait(timeout=30)
