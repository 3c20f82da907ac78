"""The three.js 3-D viewer: ``affectmotion view`` and the demo's page in real headless Chromium.

The pages must draw the figure (bone-coloured pixels in the middle of the view), play (the
shown frame advances and the picture changes), pause, scrub, switch clips, and orbit and zoom
with the mouse. The demo's ``index.html`` must do the same from ``file://`` with no server. The
live page (``serve``) gains wheel zoom beside its drag orbit. three.js is the pinned npm
release, vendored unmodified and shipped as package data.
"""

from __future__ import annotations

import fnmatch
import hashlib
import io
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from _serve import serving, viewing
from affectmotion.apps.viewer.assets import STATIC_DIR, VENDOR_DIR, motion_entry
from affectmotion.cli.main import main
from affectmotion.errors import AffectMotionError

REPO = Path(__file__).resolve().parents[1]
#: sha256 of the files of npm ``three`` 0.187.0 (build/, examples/jsm/{controls,loaders,utils}/,
#: LICENSE)
THREE_SHA256 = {
    "three.core.js": "613e370f76638fdef83926642bf256dc9615684922de1ce1f63a8583e5d78578",
    "three.module.js": "104f56145899722094556490d787aae0617cc2fc3382f31df02d724ea1aee341",
    "OrbitControls.js": "e7fca2fe9e7670a828af9b28084669a5909445b7f36f1f26cee9bf8f2961c32c",
    "GLTFLoader.js": "532ac726e120039acbcd6cf54328c57acbf7b438176afaa6951257126d11bff1",
    "BufferGeometryUtils.js": "7bda2a8ba836b2bcf67cb938d4b9e1bb5d1b1bc616817103ed858c0b58296ce7",
    "SkeletonUtils.js": "b1632a703206c3d830de9fcbe515696770d04b71a15ee6b50afa6d2c3298c86f",
    "LICENSE": "8b378ebe60e2fe500158cb0ac71cb5e8b7d92953c2abcc63a0eb90499653b5bc",
}
BACKGROUND = np.array([0xFB, 0xFA, 0xF7])


def walk(data_root: Path, style: str) -> Path:
    return data_root / f"bandai/dataset-1/data/dataset-1_walk_{style}_001.bvh"


def test_three_is_vendored_unmodified_and_shipped_as_package_data() -> None:
    assert sorted(p.name for p in VENDOR_DIR.iterdir()) == sorted(THREE_SHA256)
    for name, digest in THREE_SHA256.items():
        assert hashlib.sha256((VENDOR_DIR / name).read_bytes()).hexdigest() == digest, name
    assert "REVISION = '187'" in (VENDOR_DIR / "three.core.js").read_text(encoding="utf-8")
    # every file of the viewer's static folder is matched by a package-data pattern
    config = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
    patterns = [p.split("/") for p in config["tool"]["setuptools"]["package-data"]["affectmotion"]]
    package = STATIC_DIR.parents[2]
    for path in STATIC_DIR.rglob("*"):
        if path.is_file():
            parts = path.relative_to(package).parts
            assert any(
                len(p) == len(parts) and all(map(fnmatch.fnmatchcase, parts, p)) for p in patterns
            ), f"{path} is not package data"


@pytest.mark.parametrize(
    ("name", "text", "word"),
    [
        ("missing.bvh", None, "no such file"),
        ("broken.bvh", "HIERARCHY\nROOT x {\n", "broken.bvh"),
        ("notes.txt", "hello", "plays .bvh, a position .csv, .glb or .gltf"),
        ("text.glb", "HIERARCHY\n", "no 'glTF' header"),
        ("cut.glb", b"glTF\x02\x00\x00\x00\xff\x00\x00\x00" + bytes(12), "truncated"),
        ("bad.gltf", "{not json", "does not parse"),
        ("old.gltf", '{"asset": {"version": "1.0"}}', "not glTF 2.0"),
        ("split.gltf", '{"asset": {"version": "2.0"}, "buffers": [{"uri": "b.bin"}]}', "b.bin"),
        ("still.gltf", '{"asset": {"version": "2.0"}}', "no animation"),
    ],
)
def test_unreadable_files_are_one_line_errors(tmp_path, capsys, name, text, word) -> None:
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    elif text is not None:
        path.write_text(text)
    assert main(["view", str(path), "--no-browser", "--port", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("affectmotion: error:") and "\n" not in err and word in err, err
    assert name in err


def test_the_hostile_corpus_is_read_or_refused_in_one_line_naming_the_file(tmp_path) -> None:
    from _hostile_corpus import make_corpus

    for name, (path, expect) in make_corpus(tmp_path).items():
        try:
            entry = motion_entry(path)
        except AffectMotionError as exc:
            assert expect != "ok", f"{name}: {exc}"
            # it names the file (or the .skel beside a CSV, when that is the bad one)
            assert str(path.parent) in str(exc) and "\n" not in str(exc), f"{name}: {exc}"
            continue
        assert expect != "error", f"{name} was read"
        assert entry["frames"] >= 1 and len(entry["parents"]) == len(entry["names"]), name


def test_bad_port_is_an_error(data_root: Path, capsys) -> None:
    assert main(["view", str(walk(data_root, "sad")), "--no-browser", "--port", "70000"]) == 2
    assert "--port" in capsys.readouterr().err


def test_a_ground_carrier_is_hidden_a_walking_hips_root_is_not(data_root, tmp_path) -> None:
    # a recording: joint_Root stays at the origin (hidden as an ancestor of the moving Hips)
    rec = motion_entry(walk(data_root, "sad"))
    assert rec["names"][rec["root"]] == "Hips" and rec["hidden"] == [0]
    assert rec["fps"] == 30.0 and rec["frames"] > 100
    # a position CSV with its .skel: its root is a body part and stays drawn
    moda = motion_entry(data_root / "moda/positions/AV_StraightWalk_Mered_HVHA.csv")
    assert moda["hidden"] == [] and moda["frames"] > 100


def open_page(browser, url: str) -> tuple:
    """A page at ``url`` and the list its script and console errors are collected in."""
    page = browser.new_page(viewport={"width": 1200, "height": 900})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.goto(url)
    return page, errors


def wait_for(page, js: str, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while not page.evaluate(js):
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {js}")
        page.wait_for_timeout(100)


def shot(page, selector: str) -> np.ndarray:
    png = page.locator(selector).screenshot()
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)


def figure_pixels(img: np.ndarray) -> np.ndarray:
    """Where the figure is: coloured (the side colours, a glTF's bone mesh) or dark (the
    spine) pixels; the background and the grey ground grid (chroma 16 at most) are neither."""
    chroma = img.max(axis=-1) - img.min(axis=-1)
    return (chroma > 30) | (img.max(axis=-1) < 90)


def middle(mask: np.ndarray) -> int:
    h, w = mask.shape
    return int(mask[h // 4 : 3 * h // 4, w // 4 : 3 * w // 4].sum())


def changed(a: np.ndarray, b: np.ndarray) -> int:
    return int((np.abs(a - b).sum(axis=-1) > 30).sum())


def viewer_state(page) -> dict:
    keys = ["ready", "error", "clip", "frame", "frames", "shown", "playing"]
    js = "(keys) => Object.fromEntries(keys.map((k) => [k, window.__affectmotionViewer[k]]))"
    return page.evaluate(js, keys)


def check_plays(page) -> None:
    """The figure is drawn in the middle of the view and the frames advance."""
    wait_for(page, "() => (window.__affectmotionViewer || {}).shown > 5")
    a = shot(page, ".am-canvas")
    assert middle(figure_pixels(a)) > 800, "no figure in the middle of the view"
    shown = viewer_state(page)["shown"]
    page.wait_for_timeout(600)
    b = shot(page, ".am-canvas")
    assert viewer_state(page)["shown"] > shown + 5, "frames do not advance"
    cam = page.evaluate("window.__affectmotionViewer.camera()")
    assert np.isfinite([*cam["position"], *cam["target"]]).all(), cam
    assert changed(a, b) > 300, "the picture does not move"


def camera_distance(page) -> float:
    cam = page.evaluate("window.__affectmotionViewer.camera()")
    return float(np.linalg.norm(np.subtract(cam["position"], cam["target"])))


def drag(page, selector: str, dx: float) -> None:
    box = page.locator(selector).bounding_box()
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x + dx, y + 20, steps=6)
    page.mouse.up()


def test_view_plays_pauses_scrubs_switches_orbits_and_zooms(data_root, browser, tmp_path) -> None:
    """BVH recordings, a position CSV and glTF files (posed by three.js in the page), served by
    ``affectmotion view``."""
    from affectmotion.generate.export import write_motion
    from affectmotion.mocap.bvh import read_bvh

    moda = data_root / "moda/positions/AV_StraightWalk_Mered_HVHA.csv"  # with ECU3.skel beside
    recorded = read_bvh(walk(data_root, "sad"))
    gltf = [write_motion(tmp_path / f"sad.{x}", recorded, x) for x in ("glb", "gltf")]
    files = [walk(data_root, "sad"), walk(data_root, "proud"), moda, *gltf]
    with viewing(*files) as url:
        page, errors = open_page(browser, url)
        check_plays(page)
        names = page.locator(".am-files button").all_inner_texts()
        assert names == [f.name for f in files]
        assert files[0].name in page.locator(".am-label").inner_text()

        page.click(".am-play")  # pause: the frame stays
        frame = viewer_state(page)["frame"]
        page.wait_for_timeout(400)
        assert viewer_state(page)["frame"] == frame and not viewer_state(page)["playing"]
        page.locator(".am-scrub").fill("40")  # scrub
        wait_for(page, "() => window.__affectmotionViewer.frame === 40")
        assert "41 / " in page.locator(".am-frame").inner_text()

        # orbit (drag) and zoom (wheel) change the picture of the paused figure
        a = shot(page, ".am-canvas")
        drag(page, ".am-canvas", 250)
        page.wait_for_timeout(200)
        b = shot(page, ".am-canvas")
        assert changed(a, b) > 1000, "orbit did not change the view"
        far = camera_distance(page)
        page.mouse.wheel(0, -600)  # zoom in
        page.wait_for_timeout(300)
        assert camera_distance(page) < 0.9 * far
        assert changed(b, shot(page, ".am-canvas")) > 1000

        page.click(".am-play")
        for k in (1, 2, 3, 4):  # the second BVH, the position CSV (inches, 120 fps), glTF
            page.locator(".am-files button").nth(k).click()
            wait_for(page, f"() => window.__affectmotionViewer.clip === {k}")
            assert files[k].name in page.locator(".am-label").inner_text()
            check_plays(page)
            state = viewer_state(page)
            if k > 2:  # the glTF's animation: the recording's frames, at its rate
                assert state["frames"] == recorded.n_frames, state
                assert f"at {recorded.fps:.1f} fps" in page.locator(".am-label").inner_text()
        assert not errors, errors
        page.close()


def test_the_demo_page_plays_every_bvh_from_file_url(tmp_path, browser) -> None:
    from affectmotion.apps.demo import run_demo

    res = run_demo(tmp_path / "demo", frames=30, video="gif", progress=False)
    index = res.index.read_text(encoding="utf-8")
    for render in res.renders:  # the renders are still on the page
        assert render.relative_to(res.out_dir).as_posix() in index
    page, errors = open_page(browser, res.index.resolve().as_uri())
    check_plays(page)
    names = page.locator(".am-files button").all_inner_texts()
    assert names == sorted(p.relative_to(res.out_dir).as_posix() for p in res.bvh)
    page.locator(".am-files button").nth(5).click()
    wait_for(page, "() => window.__affectmotionViewer.clip === 5")
    check_plays(page)
    # the standard layout's ground carrier (joint_Root) draws no pole from the floor
    assert page.evaluate("window.__affectmotionMotions[5].hidden") == [0]
    assert not errors, errors
    page.close()


def test_the_live_page_orbits_and_zooms(browser) -> None:
    with serving("bandai-walk") as url:
        page, errors = open_page(browser, url)
        wait_for(page, "() => window.__frames && window.__frames.length > 10")
        page.click("#pause")  # a still figure: only the camera moves the picture
        page.wait_for_timeout(1500)
        a = shot(page, "#view")
        assert (np.abs(a - BACKGROUND).sum(axis=-1) > 60).sum() > 1500
        drag(page, "#view", 200)
        page.wait_for_timeout(300)
        b = shot(page, "#view")
        assert changed(a, b) > 500, "orbit did not change the view"
        page.mouse.wheel(0, 400)  # zoom out
        page.wait_for_timeout(300)
        assert page.evaluate("window.__viewer.cam.zoom") > 1.3
        assert changed(b, shot(page, "#view")) > 500, "zoom did not change the view"
        page.dblclick("#view")  # reset
        assert page.evaluate("window.__viewer.cam.zoom") == 1
        assert not errors, errors
        page.close()
