"""The live viewer in a real browser: headless Chromium (Debian's) driven by Playwright.

``affectmotion serve`` runs as a subprocess with the small real test model; the page must draw
the skeleton (a non-blank canvas that changes over time), stream at the served frame rate, and
when the affect pad is clicked from low to high arousal the streamed joints must move faster.
A BVH file chosen in the page or dropped on it is played.
"""

from __future__ import annotations

import base64
import io
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from _serve import serving
from test_web_model import web_model_path

FPS = 30


@pytest.fixture(scope="module")
def server_url(tmp_path_factory, data_root) -> Iterator[str]:
    with serving(str(web_model_path(tmp_path_factory, data_root)), fps=FPS) as url:
        yield url


def wait_for(page, js: str, arg=None, timeout: float = 20.0) -> None:
    """Poll ``js`` (a function of ``arg``) with page.evaluate until it is truthy. (Playwright's
    wait_for_function evaluates strings in the page, which the page's CSP forbids.)"""
    deadline = time.monotonic() + timeout
    while not page.evaluate(js, arg):
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {js}")
        page.wait_for_timeout(100)


def canvas_image(page) -> np.ndarray:
    png = page.locator("#view").screenshot()
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)


def frames_since(page, t0: float) -> list[dict]:
    """Frames the page received after page time ``t0`` (ms): header values and positions."""
    return page.evaluate(
        """(t0) => window.__frames.filter(f => f.t > t0).map(f => ({
            frame: f.frame, valence: f.valence, arousal: f.arousal, t: f.t,
            pos: Array.from(f.pos)}))""",
        t0,
    )


def joint_speed(frames: list[dict], fps: float) -> float:
    """Mean joint speed (file units per second) over consecutive streamed frames."""
    idx = np.array([f["frame"] for f in frames])
    pos = np.array([f["pos"] for f in frames]).reshape(len(frames), -1, 3)
    consecutive = np.diff(idx) == 1
    step = np.linalg.norm(np.diff(pos, axis=0), axis=-1).mean(axis=1)
    assert consecutive.sum() > 20, "too few consecutive frames"
    return float(step[consecutive].mean() * fps)


def click_pad(page, valence: float, arousal: float, limit: float = 1.5) -> None:
    box = page.locator("#pad").bounding_box()
    x = box["x"] + box["width"] * (0.5 + 0.5 * valence / limit)
    y = box["y"] + box["height"] * (0.5 - 0.5 * arousal / limit)
    page.mouse.click(x, y)


def settled_frames(page, arousal: float, seconds: float) -> list[dict]:
    """Wait until the streamed state reaches ``arousal``, then record ``seconds`` of frames."""
    wait_for(
        page,
        "(a) => window.__frames.length && Math.abs(window.__frames.at(-1).arousal - a) < 1e-3",
        arousal,
    )
    page.wait_for_timeout(1500)  # let the motion follow the new context
    t0 = page.evaluate("performance.now()")
    page.wait_for_timeout(int(seconds * 1000))
    return frames_since(page, t0)


def open_page(browser, url: str, console: bool = True) -> tuple:
    """A new page at ``url`` and the list its script errors (and, with ``console``, its
    console errors) are collected in."""
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    if console:
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.goto(url)
    return page, errors


def test_page_draws_streams_and_arousal_speeds_up_the_joints(server_url, browser) -> None:
    page, errors = open_page(browser, server_url)
    wait_for(page, "() => window.__frames && window.__frames.length > 40", timeout=30)
    assert page.locator("#conn").get_attribute("data-state") == "open"

    # the skeleton is drawn: many non-background pixels, and the picture moves
    a = canvas_image(page)
    page.wait_for_timeout(500)
    b = canvas_image(page)
    background = np.array([0xFB, 0xFA, 0xF7])
    drawn = (np.abs(a - background).sum(axis=-1) > 60).sum()
    changed = (np.abs(a - b).sum(axis=-1) > 30).sum()
    assert drawn > 1500, f"only {drawn} drawn pixels"
    assert changed > 300, f"only {changed} pixels changed in 0.5 s"

    # the frame rate readout and the measured arrival rate are near the served rate
    t0 = page.evaluate("performance.now()")
    page.wait_for_timeout(2000)
    recent = frames_since(page, t0)
    assert 0.75 * 2 * FPS <= len(recent) <= 1.25 * 2 * FPS
    shown = int(page.locator("#fps").inner_text().split()[0])
    assert 0.7 * FPS <= shown <= 1.3 * FPS

    # a second browser tab gets its own session and its own stream
    other = browser.new_page(viewport={"width": 1000, "height": 700})
    other.goto(server_url)
    wait_for(other, "() => window.__frames && window.__frames.length > 10", timeout=30)
    ids = [p.locator("#session").inner_text() for p in (page, other)]
    assert ids[0] != ids[1] and all(i.startswith("s") for i in ids)
    other.close()

    # steer: low arousal, then high arousal; joints must move faster
    click_pad(page, 0.0, -1.0)
    low = settled_frames(page, -1.0, 4.0)
    assert page.locator("#word").inner_text() in ("tired", "sleepy", "bored")
    click_pad(page, 0.0, 1.0)
    high = settled_frames(page, 1.0, 4.0)
    assert page.locator("#word").inner_text() in ("alert", "tense", "excited")
    assert page.locator("#zone").inner_text() == "NVHA"
    s_low, s_high = joint_speed(low, FPS), joint_speed(high, FPS)
    print(f"mean joint speed: arousal -1 {s_low:.1f}, arousal +1 {s_high:.1f} (cm/s)")
    assert s_high > 1.15 * s_low
    # this model has no tempo context: no tempo slider; no movement context: no movement
    # buttons; every model turns
    assert page.locator("#tempo-box").is_hidden()
    assert page.locator("#movement-box").is_hidden()
    assert page.locator("#movements button").count() == 0
    assert page.locator("#turn-box").is_visible()
    assert not errors, errors
    page.close()


def test_the_tempo_slider_sets_the_pace_of_the_shipped_tempo_model(browser) -> None:
    from affectmotion.model.checkpoint import load_checkpoint
    from affectmotion.pretrained import model_path

    table = load_checkpoint(model_path("bandai-walk-tempo")).context.implied["tempo"]
    with serving("bandai-walk-tempo") as url:
        page, errors = open_page(browser, url)
        wait_for(page, "() => window.__frames && window.__frames.length > 10", timeout=30)
        assert page.locator("#tempo-box").is_visible()
        slider = page.locator("#tempo")
        assert float(slider.get_attribute("min")) == pytest.approx(table.lo)
        assert float(slider.get_attribute("max")) == pytest.approx(table.hi)
        assert page.locator("#tempo-auto").is_checked()
        # at the neutral state, slowest then fastest pace the slider offers
        speeds = []
        for value in (table.lo, table.hi):
            slider.fill(f"{value:.2f}")
            assert not page.locator("#tempo-auto").is_checked()
            assert "per second" in page.locator("#tempo-value").inner_text()
            page.wait_for_timeout(5000)  # the tempo follows at 1.5 sd/s, then the gait
            t0 = page.evaluate("performance.now()")
            page.wait_for_timeout(4000)
            speeds.append(joint_speed(frames_since(page, t0), FPS))
        print(f"mean joint speed at tempo {table.lo:.2f} and {table.hi:.2f}: {speeds}")
        assert speeds[1] > 1.5 * speeds[0]
        page.locator("#tempo-auto").check()
        assert page.locator("#tempo-value").inner_text() == "From the affect."
        assert not errors, errors
        page.close()


def root_motion_of(frames: list[dict], names: list[str]) -> tuple[float, float, float]:
    """(velocity along where the hips face, speed (cm/s), how far the travel direction turned
    left from the first half of ``frames`` to the second, degrees) of a Bandai figure."""
    pos = np.array([f["pos"] for f in frames], np.float64).reshape(len(frames), -1, 3)
    across = (pos[:, names.index("UpperLeg_L")] - pos[:, names.index("UpperLeg_R")]).mean(0)
    forward = np.array([-across[2], across[0]]) / np.hypot(across[0], across[2])
    root = pos[:, names.index("Hips")][:, [0, 2]]
    seconds = (frames[-1]["frame"] - frames[0]["frame"]) / FPS
    v = (root[-1] - root[0]) / seconds
    half = len(root) // 2
    d0, d1 = root[half] - root[0], root[-1] - root[half]
    turned = np.degrees(np.arctan2(d1[0], d1[1]) - np.arctan2(d0[0], d0[1]))
    return float(v @ forward), float(np.hypot(*v)), float((turned + 180) % 360 - 180)


def test_movement_buttons_and_the_turn_control_steer_the_locomotion_model(browser) -> None:
    from affectmotion.corpus.movement import LOCOMOTION

    with serving("bandai-locomotion") as url:
        page, errors = open_page(browser, url)
        wait_for(page, "() => window.__frames && window.__frames.length > 10", timeout=30)
        assert page.locator("#movement-box").is_visible()
        assert page.locator("#movements button").all_inner_texts() == list(LOCOMOTION)
        names = page.evaluate("window.__viewer.hello.names")

        def button(m: str):
            return page.locator(f'#movements button[data-movement="{m}"]')

        def measure(seconds: float = 2.0) -> tuple[float, float, float]:
            page.wait_for_timeout(1500)  # the switch's blend, then the new gait
            t0 = page.evaluate("performance.now()")
            page.wait_for_timeout(int(seconds * 1000))
            return root_motion_of(frames_since(page, t0), names)

        assert button("walk").get_attribute("aria-pressed") == "true"
        walk = measure()
        button("walk-back").click()
        assert button("walk-back").get_attribute("aria-pressed") == "true"
        assert button("walk").get_attribute("aria-pressed") == "false"
        back = measure()
        button("run").click()
        run = measure()
        print(f"velocity along the facing, speed (cm/s): walk {walk[:2]}, walk-back {back[:2]}, "
              f"run {run[:2]}")  # fmt: skip
        assert walk[0] > 40 and back[0] < -30 and run[0] > 40  # back moves backwards
        assert run[1] > 1.3 * walk[1]

        # the turn slider: its left end turns left (+), at the rate it shows
        button("walk").click()
        page.locator("#turn").fill("-90")
        assert page.locator("#turn-value").inner_text() == "Turning left at 90 °/s."
        left = measure()
        page.locator("#turn").fill("90")
        right = measure()
        print(f"travel turned {left[2]:.0f} and {right[2]:.0f} degrees in 1 s")
        assert left[2] > 45 and right[2] < -45
        page.click("#straight")
        assert page.locator("#turn-value").inner_text() == "Straight on."
        # keys: Q turns left by 15 degrees/s a press, a digit picks a movement type
        click_pad(page, 0.0, 0.0)  # the pad has the focus: the keys still work
        page.keyboard.press("q")
        assert page.locator("#turn-value").inner_text() == "Turning left at 15 °/s."
        page.keyboard.press("2")
        assert button("walk-back").get_attribute("aria-pressed") == "true"
        assert not errors, errors
        page.close()


def test_page_plays_a_chosen_and_a_dropped_bvh(server_url, browser, data_root: Path) -> None:
    path = data_root / "bandai/dataset-1/data/dataset-1_walk_sad_001.bvh"
    page, errors = open_page(browser, server_url, console=False)
    wait_for(page, "() => window.__frames && window.__frames.length > 5", timeout=30)
    page.set_input_files("#file", str(path))
    wait_for(page, "() => document.getElementById('mode').dataset.mode === 'file'")
    assert path.stem in page.locator("#mode").inner_text()
    frames = page.evaluate("window.__viewer.file.frames")
    assert frames > 100
    a = canvas_image(page)
    page.wait_for_timeout(400)
    b = canvas_image(page)
    assert (np.abs(a - b).sum(axis=-1) > 30).sum() > 300  # the file's figure moves

    page.click("#live")
    assert page.locator("#mode").get_attribute("data-mode") == "live"

    # a real drop event carrying the file
    other = data_root / "bandai/dataset-1/data/dataset-1_walk_proud_001.bvh"
    b64 = base64.b64encode(other.read_bytes()).decode("ascii")
    dt = page.evaluate_handle(
        """([b64, name]) => {
            const bytes = Uint8Array.from(atob(b64), c => c.charCodeAt(0));
            const dt = new DataTransfer();
            dt.items.add(new File([bytes], name));
            return dt;
        }""",
        [b64, other.name],
    )
    page.dispatch_event("#view", "drop", {"dataTransfer": dt})
    wait_for(page, "(n) => document.getElementById('mode').textContent.includes(n)", other.stem)
    # a broken file is reported, not played
    page.click("#live")
    dt_bad = page.evaluate_handle(
        """() => { const dt = new DataTransfer();
            dt.items.add(new File(["HIERARCHY\\nROOT x {"], "broken.bvh")); return dt; }"""
    )
    page.dispatch_event("#view", "drop", {"dataTransfer": dt_bad})
    wait_for(page, "() => document.getElementById('message').classList.contains('error')")
    assert "broken.bvh" in page.locator("#message").inner_text()
    assert page.locator("#mode").get_attribute("data-mode") == "live"
    assert not errors, errors
    page.close()
