"""The report checked in a real browser: ``kneecosim report --only ...`` opened in
headless Chromium must show every image decoded, log no console error, and have every
table-of-contents anchor resolve. The checks run on the report's output, not its code.

Chromium is Debian's ``chromium`` (``.ci/run`` installs it when missing). Without it the tests
skip with the reason printed, except in CI (``CI`` set), where they fail.
"""

from __future__ import annotations

import contextlib
import io
import os
from pathlib import Path

import pytest
from headless_browser import find_chromium, inspect_page

from kneecosim.cli import main

if find_chromium() is None:
    if os.environ.get("CI"):
        raise RuntimeError("CI: chromium is missing (.ci/run installs Debian's chromium)")
    pytest.skip("chromium is not installed (apt-get install chromium)", allow_module_level=True)

CHECK = r"""(() => {
  const images = [...document.images].map(i => ({
    alt: i.alt, complete: i.complete, width: i.naturalWidth, height: i.naturalHeight}));
  const target = (h) => {
    const id = decodeURIComponent(h.slice(1));
    return id && (document.getElementById(id) || document.getElementsByName(id)[0]);
  };
  const links = [...document.querySelectorAll('a[href^="#"]')].map(a => a.getAttribute('href'));
  return {images, links, unresolved: links.filter(h => !target(h))};
})()"""


@pytest.fixture(scope="module")
def report_page(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("report_browser")
    with contextlib.redirect_stdout(io.StringIO()):
        code = main(["report", "--out", str(out), "--only", "fes_step", "--quiet",
                     "--bench-repeat", "1"])  # fmt: skip
    assert code == 0
    return out / "index.html"


def test_report_in_headless_chromium(report_page):
    seen = inspect_page(report_page, CHECK)
    assert seen.errors == []  # console errors, exceptions, failed loads
    images = seen.result["images"]
    assert images, "the report shows no figure"
    undecoded = [i["alt"] for i in images if not (i["complete"] and i["width"] > 0)]
    assert undecoded == []
    assert len(seen.result["links"]) >= 3  # a table of contents
    assert seen.result["unresolved"] == []


def test_the_browser_check_catches_a_broken_page(tmp_path):
    page = tmp_path / "broken.html"
    page.write_text(
        "<!doctype html><html><head><title>t</title></head><body>"
        "<a href='#here'>ok</a> <a href='#nowhere'>dangling</a><h2 id='here'>here</h2>"
        "<img alt='broken' src='data:image/png;base64,AAAA'>"
        "<img alt='fine' src='data:image/gif;base64,R0lGODlhAQABAAAAACwAAAAAAQABAAA='>"
        "<script>console.error('boom')</script></body></html>"
    )
    seen = inspect_page(page, CHECK)
    assert any("boom" in e for e in seen.errors)
    assert [i["alt"] for i in seen.result["images"] if i["width"] == 0] == ["broken"]
    assert seen.result["unresolved"] == ["#nowhere"]
