"""A real browser on a report page: headless Chromium (Debian's ``chromium-headless-shell`` or
``chromium``) loads the HTML file, says what it rendered (``probe``: each image decoded or
not, the tables, the page height, where each figure lies) and takes screenshots (of the first
screen, or of single figures cut from a full-page shot at the positions the probe measured,
at the same window width). Used by the browser test and by ``tools/report_screenshots.py``."""
from __future__ import annotations

import json
import shutil
import subprocess
import tempfile
from pathlib import Path

BROWSERS = ("chromium-headless-shell", "chromium", "chromium-browser", "google-chrome")
WIDTH = 1280  # px: the window width of every probe and screenshot
# runs after the page has loaded; writes what it found into the document's title, which
# --dump-dom prints (the page itself holds no script)
PROBE = """<script>
window.addEventListener('load', () => {
  const images = [...document.images].map(i => ({alt: i.alt, complete: i.complete,
                                                   width: i.naturalWidth, height: i.naturalHeight}));
  const figures = {};
  for (const f of document.querySelectorAll('figure[id]')) {
    const r = f.getBoundingClientRect();
    figures[f.id] = {top: r.top + window.scrollY, height: r.height};
  }
  const result = {images, figures, tables: document.querySelectorAll('table').length,
                  headings: [...document.querySelectorAll('h1, h2')].map(h => h.textContent),
                  height: document.documentElement.scrollHeight};
  document.title = 'PROBE' + JSON.stringify(result);
});
</script>"""


class BrowserMissing(RuntimeError):
    """No headless Chromium on this machine."""


def find_browser() -> str:
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    raise BrowserMissing("no headless Chromium found (tried " + ", ".join(BROWSERS) + "); on Debian: "
                         "apt-get install chromium-headless-shell")


def _run(args: list[str], timeout: float = 120.0) -> str:
    command = [find_browser(), "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--headless", *args]
    done = subprocess.run(command, capture_output=True, text=True, timeout=timeout)
    if done.returncode != 0:
        raise RuntimeError(f"{command[0]} exited {done.returncode}: {done.stderr[-2000:]}")
    return done.stdout


def probe(page: Path, width: int = WIDTH) -> dict:
    """What the browser rendered of ``page`` (a copy with the probe script is loaded)."""
    page = Path(page)
    with tempfile.TemporaryDirectory() as tmp:
        copy = Path(tmp) / page.name
        copy.write_text(page.read_text().replace("</body>", PROBE + "</body>"))
        dom = _run([f"--window-size={width},900", "--virtual-time-budget=10000", "--dump-dom", copy.as_uri()])
    start = dom.find("<title>PROBE")
    if start < 0:
        raise RuntimeError("the probe did not run: the page did not finish loading")
    import html

    text = dom[start + len("<title>PROBE"):dom.index("</title>", start)]
    return json.loads(html.unescape(text))


def screenshot(page: Path, out: Path, width: int = WIDTH, height: int = 900) -> Path:
    """A PNG of the first ``height`` pixels of ``page`` at ``width``."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    _run([f"--window-size={width},{height}", "--virtual-time-budget=10000", f"--screenshot={out.resolve()}",
          Path(page).resolve().as_uri()])
    return out


def figure_screenshots(page: Path, anchors: dict[str, Path], width: int = WIDTH, margin: int = 12) -> dict[str, Path]:
    """``anchors``: figure id (``fig-...``) -> PNG path; each figure as the browser shows it,
    cut from one full-page screenshot."""
    from PIL import Image

    found = probe(page, width)
    missing = [a for a in anchors if a not in found["figures"]]
    if missing:
        raise KeyError(f"no figure {', '.join(missing)} in {page}; it has {', '.join(found['figures'])}")
    with tempfile.TemporaryDirectory() as tmp:
        full = screenshot(page, Path(tmp) / "full.png", width, int(found["height"]) + 20)
        with Image.open(full) as image:
            for anchor, out in anchors.items():
                box = found["figures"][anchor]
                top = max(0, int(box["top"]) - margin)
                bottom = min(image.height, int(box["top"] + box["height"]) + margin)
                Path(out).parent.mkdir(parents=True, exist_ok=True)
                image.crop((0, top, image.width, bottom)).save(out)
    return anchors


__all__ = ["BrowserMissing", "figure_screenshots", "find_browser", "probe", "screenshot"]
