"""The report in a real browser: headless Chromium at 1400 px and its
print-to-PDF. Skips (with the reason) where no Chromium is installed; CI
installs Debian's ``chromium``."""
from __future__ import annotations

import re
import shutil
import subprocess
import tempfile

import numpy as np
import pytest

from ftlab.report.build import ExperimentInput, SimulationInput, build_report
from test_report_fixtures import DENSE, LOOSE, SIM_DENSE, SIM_LOOSE, write_eta, write_heights, write_run

BROWSER = next((b for b in ("chromium", "chromium-browser", "google-chrome") if shutil.which(b)), None)
pytestmark = pytest.mark.skipif(BROWSER is None, reason="no chromium on PATH (apt-get install chromium)")
WIDTH = 1400


def _chromium(*args, timeout=120):
    with tempfile.TemporaryDirectory() as profile:  # a fresh profile: no state from other runs
        cmd = [BROWSER, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--mute-audio",
               "--no-first-run", "--disable-background-networking", "--disable-component-update",
               "--disable-sync", f"--user-data-dir={profile}", *args]
        subprocess.run(cmd, check=True, capture_output=True, timeout=timeout)


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    d = tmp_path_factory.mktemp("browser")
    exps = [ExperimentInput(write_eta(d / "eta_loose.csv", LOOSE, seed=1), heights=write_heights(d / "h.csv")),
            ExperimentInput(write_eta(d / "eta_dense.csv", DENSE, seed=2))]
    sims = [SimulationInput(write_run(d / "run_loose", SIM_LOOSE, seed=3)),
            SimulationInput(write_run(d / "run_dense", SIM_DENSE, seed=4))]
    res = build_report(exps, sims, d / "rep", paper_reference=True)
    return d, res["html"]


def test_screen_at_1400px_has_no_horizontal_overflow(page):
    import cv2

    d, html = page
    png = d / "screen.png"
    _chromium(f"--window-size={WIDTH},6000", f"--screenshot={png}", html.as_uri())
    img = cv2.imread(str(png), cv2.IMREAD_GRAYSCALE)
    assert img is not None and img.shape[1] == WIDTH
    # the body is at most 1180 px wide and centred: the outer 60 px on each side
    # stay page background (white) unless a table or figure spills past the page
    for strip in (img[:, :60], img[:, -60:]):
        assert np.count_nonzero(strip < 250) == 0


def test_figures_are_decoded_and_drawn(page):
    import cv2

    d, html = page
    _chromium(f"--window-size={WIDTH},3000", f"--screenshot={d / 'shot.png'}", html.as_uri())
    img = cv2.imread(str(d / "shot.png"), cv2.IMREAD_COLOR)
    # reference: the same page with its images broken. With the figures drawn,
    # the loose start's blue (#1f77b4) and the dense start's red (#d62728) are on screen.
    def colours(im):
        b, g, r = (im[..., i].astype(int) for i in range(3))
        blue = (abs(b - 0xb4) < 30) & (abs(g - 0x77) < 30) & (abs(r - 0x1f) < 30)
        red = (abs(r - 0xd6) < 30) & (abs(g - 0x27) < 30) & (abs(b - 0x28) < 30)
        return int(blue.sum()), int(red.sum())

    blue, red = colours(img)
    assert blue > 200 and red > 200
    bare = d / "bare.html"
    bare.write_text(html.read_text().replace("data:image/png;base64,", "data:image/png;base64,AAAA"))
    _chromium(f"--window-size={WIDTH},3000", f"--screenshot={d / 'bare.png'}", bare.as_uri())
    b2, r2 = colours(cv2.imread(str(d / "bare.png"), cv2.IMREAD_COLOR))
    assert r2 < 20  # the red is the figures' (the page's own red text is another shade)


def test_print_to_pdf_paginates_on_a4(page):
    d, html = page
    pdf = d / "report.pdf"
    _chromium("--no-pdf-header-footer", f"--print-to-pdf={pdf}", html.as_uri())
    data = pdf.read_bytes()
    pages = len(re.findall(rb"/Type\s*/Page[^s]", data))
    assert pages >= 3  # the page is several A4 sheets long, not one shrunk sheet
    # every sheet is A4 (595 x 842 pt, @page size in html.CSS)
    boxes = re.findall(rb"/MediaBox\s*\[\s*0 0 ([\d.]+) ([\d.]+)\s*\]", data)
    assert boxes and all(abs(float(w) - 595.9) < 2 and abs(float(h) - 842.9) < 2 for w, h in boxes)
