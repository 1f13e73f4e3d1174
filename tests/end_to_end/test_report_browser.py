"""The demo's report.html in a real browser (headless Chromium) and its PDF through pdftoppm.

Chromium loads a copy of the page with a small script appended that, after the load
event, writes into the DOM how many images there are and how many did not decode
(``complete && naturalWidth > 0``); ``--dump-dom`` prints that DOM. A screenshot and the
PDF's pages (PNG, pdftoppm) are kept under the test's tmp folder (paths printed).
Without Chromium or poppler the tests are skipped, naming the Debian packages.
"""

from __future__ import annotations

import re
import shutil
import subprocess

import numpy as np
import pytest
from matplotlib.image import imread

from bayesaero.report.document import BROWSER_PACKAGES, print_pdf, run_chromium

_MISSING = [exe for exe in ("chromium", "pdftoppm") if shutil.which(exe) is None]
pytestmark = pytest.mark.skipif(bool(_MISSING), reason=(
    f"{', '.join(_MISSING)} not on PATH: install the Debian packages {' and '.join(BROWSER_PACKAGES)} "
    f"(apt-get install {' '.join(BROWSER_PACKAGES)}; .ci/run does)"))

_PROBE = """<script>
window.addEventListener("load", function () {
  var imgs = Array.prototype.slice.call(document.images);
  var broken = imgs.filter(function (i) { return !(i.complete && i.naturalWidth > 0); });
  document.body.setAttribute("data-images", String(imgs.length));
  document.body.setAttribute("data-broken", String(broken.length));
  document.body.setAttribute("data-broken-ids", broken.map(function (i) { return i.parentNode.id; }).join(" "));
});
</script>
"""


def _non_blank(png_path) -> float:
    """Share of pixels that are not (near) white."""
    img = imread(png_path)
    rgb = img[..., :3] if img.ndim == 3 else img[..., None]
    return float(np.mean(np.any(rgb < 0.9, axis=-1)))


def test_every_figure_of_the_demo_report_loads_in_chromium(demo_run, tmp_path):
    page = demo_run.out / "report.html"
    text = page.read_text(encoding="utf-8")
    n_img = text.count("<img ")
    assert n_img >= 20, "the demo's report has the flight, coefficient, identifiability and posterior figures"
    assert 'class="figure-failed"' not in text, "every figure of the demo's report was drawn"
    probe = tmp_path / "report-probe.html"
    probe.write_text(text.replace("</body>", _PROBE + "</body>"), encoding="utf-8")
    proc = run_chromium("--virtual-time-budget=20000", "--dump-dom", probe.as_uri())
    body = re.search(r"<body[^>]*>", proc.stdout)
    assert body, f"chromium printed no DOM (exit {proc.returncode}): {proc.stderr[-800:]}"
    attrs = dict(re.findall(r'(data-[a-z-]+)="([^"]*)"', body.group(0)))
    assert attrs.get("data-images") == str(n_img), attrs
    assert attrs.get("data-broken") == "0", f"figures that did not load: {attrs.get('data-broken-ids')}"

    shot = tmp_path / "report-screenshot.png"
    proc = run_chromium("--hide-scrollbars", "--window-size=1280,2400", f"--screenshot={shot}", page.as_uri())
    assert shot.is_file(), proc.stderr[-800:]
    print(f"screenshot of the demo report: {shot}")
    assert _non_blank(shot) > 0.02


def test_the_pdf_of_the_demo_report_has_non_blank_pages(demo_run, tmp_path):
    pdf = print_pdf(demo_run.out / "report.html", tmp_path / "report.pdf")
    assert pdf.read_bytes().startswith(b"%PDF")
    subprocess.run(["pdftoppm", "-png", "-r", "40", str(pdf), str(tmp_path / "page")], check=True, timeout=300)
    pages = sorted(tmp_path.glob("page-*.png"))
    print(f"PDF of the demo report: {pdf}; {len(pages)} pages as PNG in {tmp_path}")
    assert len(pages) >= 5
    shares = [_non_blank(p) for p in pages]
    # No blank page (the last may hold a few table rows only); most are figures and tables.
    assert min(shares) > 5e-4 and float(np.median(shares)) > 0.02, dict(zip((p.name for p in pages), shares))
