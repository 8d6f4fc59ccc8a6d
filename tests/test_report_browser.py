"""The report in a real browser: Debian's chromium, headless screenshot.

Skips when chromium is not installed (``apt-get install -y chromium``); the
same check by hand is in docs/report.md.
"""
from __future__ import annotations

import shutil
import subprocess
import tempfile

import numpy as np
import pytest

from ftlab.report.build import ExperimentInput, build_report
from test_report_fixtures import DENSE, LOOSE, write_eta

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run"]


def screenshot(html, png, size=(1280, 2000)):
    with tempfile.TemporaryDirectory() as profile:
        subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={profile}", f"--screenshot={png}",
                        f"--window-size={size[0]},{size[1]}", html.resolve().as_uri()],
                       check=True, capture_output=True, timeout=120)


@pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed")
def test_report_renders_in_chromium(tmp_path):
    import cv2

    e1 = write_eta(tmp_path / "eta_loose.csv", LOOSE, seed=1)
    e2 = write_eta(tmp_path / "eta_dense.csv", DENSE, seed=2)
    res = build_report([ExperimentInput(e1), ExperimentInput(e2)], [], tmp_path / "r", paper_reference=True)
    shot = tmp_path / "shot.png"
    screenshot(res["html"], shot)
    img = cv2.imread(str(shot), cv2.IMREAD_COLOR)
    assert img is not None and img.shape[:2] == (2000, 1280)
    # reference: the same page without its figures. With the figures decoded
    # and drawn, the plots' coloured markers (matplotlib C0 blue, C1 orange)
    # are on screen; a page whose images failed to load has none.
    b, g, r = (img[..., i].astype(int) for i in range(3))
    blue = (b > 150) & (r < 80) & (g > 90) & (g < 150)     # C0 = #1f77b4
    orange = (r > 230) & (g > 100) & (g < 160) & (b < 60)  # C1 = #ff7f0e
    assert blue.sum() > 200 and orange.sum() > 200
    text = res["html"].read_text()
    bare = tmp_path / "bare.html"
    bare.write_text(text.replace("data:image/png;base64,", "data:image/png;base64,AAAA"))
    screenshot(bare, tmp_path / "bare.png")
    img2 = cv2.imread(str(tmp_path / "bare.png"), cv2.IMREAD_COLOR)
    b2, g2, r2 = (img2[..., i].astype(int) for i in range(3))
    assert ((r2 > 230) & (g2 > 100) & (g2 < 160) & (b2 < 60)).sum() < 20  # no C1 orange without the figures
    # the text is laid out: dark pixels (the headings, tables) cover some of the page
    assert np.mean(img.mean(axis=2) < 100) > 0.002


@pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed")
def test_report_prints_to_pdf(tmp_path):
    import re

    e1 = write_eta(tmp_path / "eta_loose.csv", LOOSE, seed=1)
    res = build_report([ExperimentInput(e1)], [], tmp_path / "r")
    pdf = tmp_path / "print.pdf"
    with tempfile.TemporaryDirectory() as profile:
        subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={profile}", f"--print-to-pdf={pdf}",
                        "--no-pdf-header-footer", res["html"].resolve().as_uri()],
                       check=True, capture_output=True, timeout=120)
    data = pdf.read_bytes()
    assert data[:5] == b"%PDF-"
    # the print stylesheet lays the page out on A4 (595 x 842 pt) and it takes more than one sheet
    pages = re.findall(rb"/Type\s*/Page[^s]", data)
    assert len(pages) >= 2
    box = re.search(rb"/MediaBox\s*\[\s*0\s+0\s+([\d.]+)\s+([\d.]+)", data)
    assert box and abs(float(box.group(1)) - 595) < 2 and abs(float(box.group(2)) - 842) < 2
