"""A scripted participant in real headless Chromium completes the questionnaire by clicking
the affect grid; the database holds exactly the clicked positions. The study is prepared from
real mocap files with the project renderer, and analysed afterwards with the CLI."""

from __future__ import annotations

import json
from urllib.parse import parse_qs, urlparse

import pytest
from playwright.sync_api import sync_playwright

from _browser import launch_chromium
from affectmotion.apps.study.manifest import load_manifest
from affectmotion.apps.study.storage import hash_token
from affectmotion.cli.main import main
from test_study_helpers import ServerProcess, db_rows, prepare_argv, ratings_of

PLAYS_SQL = (
    "SELECT r.plays FROM ratings r JOIN participants p ON p.id = r.participant_id "
    "WHERE p.token_hash = ? ORDER BY r.position"
)
TARGETS = [(0.5, 0.5), (-0.8, 0.3), (0.0, -0.9), (0.9, -0.2), (-0.4, -0.45), (0.25, 0.75)]


def grid_point(page, valence: float, arousal: float) -> tuple[float, float]:
    """Page coordinates of a grid position, from the canvas box and its layout attributes."""
    box = page.locator("#grid").bounding_box()
    d = page.eval_on_selector("#grid", "c => ({...c.dataset})")
    sx, sy = box["width"] / float(d["width"]), box["height"] / float(d["height"])
    left, top, size = float(d["gridLeft"]), float(d["gridTop"]), float(d["gridSize"])
    x = left + (valence + 1) / 2 * size
    y = top + (1 - arousal) / 2 * size
    return box["x"] + x * sx, box["y"] + y * sy


def wait_for_clip(page, k: int, total: int, previous: str | None) -> str:
    page.wait_for_selector("#rating", state="visible", timeout=10000)
    page.wait_for_function(
        "([p, label]) => document.getElementById('grid').dataset.clip !== p && "
        "document.getElementById('progress-text').textContent === label",
        arg=[previous or "", f"Video {k + 1} of {total}"],
        timeout=10000,
    )
    return page.eval_on_selector("#grid", "c => c.dataset.clip")


def prepare_real_study(tmp_path, data_root):
    """Six real clips (five recorded, one labelled generated), cut to one second each."""
    d1 = data_root / "bandai" / "dataset-1" / "data"
    clips = [d1 / f"dataset-1_walk_{s}_001.bvh" for s in ("happy", "sad", "angry", "tired")]
    clips.append(data_root / "moda" / "positions" / "AV_StraightWalk_Mered_HVLA.csv")
    generated = d1 / "dataset-1_walk_proud_001.bvh"
    labels = tmp_path / "labels.csv"
    labels.write_text(f"path,valence,arousal,source_kind\n{generated},0.5,0.5,generated\n")
    study = tmp_path / "study"
    assert main(prepare_argv([*clips, generated], labels, study, "1", 9)) == 0
    return study, load_manifest(study)


def test_scripted_participant_completes_the_questionnaire(tmp_path, data_root) -> None:
    study, manifest = prepare_real_study(tmp_path, data_root)
    total = len(manifest.clips)
    assert total == len(TARGETS)
    srv = ServerProcess(study, tmp_path / "db.sqlite", seed=2)
    clicked: list[tuple[str, float, float]] = []
    try:
        with sync_playwright() as pw:
            browser = launch_chromium(pw)
            ctx = browser.new_context(viewport={"width": 1280, "height": 900})
            page = ctx.new_page()
            page.goto(srv.url + "/")
            page.wait_for_selector("#consent", state="visible")
            assert page.is_disabled("#start")
            page.check("#agree")
            page.click("#start")
            token = None
            previous = None
            for k, (v, a) in enumerate(TARGETS):
                clip = wait_for_clip(page, k, total, previous)
                if token is None:
                    token = parse_qs(urlparse(page.url).query)["p"][0]
                    # The clip's video really decodes in the browser.
                    page.wait_for_function(
                        "() => { const v = document.getElementById('video');"
                        " return v.readyState >= 2 && v.videoWidth > 0; }",
                        timeout=10000,
                    )
                    assert page.eval_on_selector("#video", "v => v.currentSrc").endswith(
                        f"/media/{clip}.mp4"
                    )
                    # A click outside the grid square is no rating.
                    box = page.locator("#grid").bounding_box()
                    page.mouse.click(box["x"] + 10, box["y"] + 10)
                    assert page.is_disabled("#next")
                    page.click("#replay")
                assert page.is_disabled("#next")
                # A first click, then a corrected one: the last mark counts.
                page.mouse.click(*grid_point(page, -v, -a))
                page.mouse.click(*grid_point(page, v, a))
                assert page.is_enabled("#next")
                page.click("#next")
                clicked.append((clip, v, a))
                previous = clip
                if k == 2:
                    # Reload mid-way: the participant continues at video 4.
                    page.wait_for_function(
                        "() => document.getElementById('progress-text').textContent"
                        f" === 'Video 4 of {total}'",
                        timeout=10000,
                    )
                    page.reload()
                    page.wait_for_selector("#rating", state="visible")
                    # The link with the token resumes in a browser without the cookie.
                    other = browser.new_context().new_page()
                    other.goto(f"{srv.url}/?p={token}")
                    other.wait_for_selector("#rating", state="visible")
                    assert other.text_content("#progress-text") == f"Video 4 of {total}"
                    other.context.close()
                    previous = None
            page.wait_for_selector("#thanks", state="visible", timeout=10000)
            text = page.evaluate("document.documentElement.outerHTML").lower()
            for word in ("generated", "recorded", "synthes", "dataset-1", "bvh", "walk_"):
                assert word not in text
            # Reloading after the end shows the thank-you page again.
            page.reload()
            page.wait_for_selector("#thanks", state="visible")
            browser.close()
    finally:
        srv.stop()

    stored = ratings_of(srv.db, token)
    assert [c for c, _, _, _ in stored] == [c for c, _, _ in clicked]
    assert [pos for _, pos, _, _ in stored] == list(range(total))
    pixel = 2.0 / 360  # one CSS pixel of the 360-px grid, in rating units
    for (_, _, sv, sa), (_, v, a) in zip(stored, clicked, strict=True):
        assert abs(sv - v) <= pixel and abs(sa - a) <= pixel, (sv, sa, v, a)
    plays = [row[0] for row in db_rows(srv.db, PLAYS_SQL, (hash_token(token),))]
    assert plays[0] == 2 and all(p >= 1 for p in plays)

    # The analysis of this one participant's ratings (CLI).
    report = tmp_path / "report"
    assert main(["study", "analyze", str(study), "--db", str(srv.db), "--out", str(report)]) == 0
    analysis = json.loads((report / "analysis.json").read_text())
    assert analysis["n_ratings"] == total and analysis["n_clips_by_kind"]["generated"] == 1
    per_clip = {c["clip_id"]: c for c in analysis["clips"]}
    for clip, v, a in clicked:
        assert per_clip[clip]["mean_valence"] == pytest.approx(v, abs=pixel)
        assert per_clip[clip]["mean_arousal"] == pytest.approx(a, abs=pixel)
