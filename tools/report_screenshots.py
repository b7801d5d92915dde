"""Screenshots of a demo report as headless Chromium shows it, for the README:
``python tools/report_screenshots.py runs/demo/report.html --out docs``.

Writes ``report_first_screen.png`` (the first 1280 x 900 pixels) and one PNG per figure
named in ``FIGURES``, each cut from a full-page screenshot where the browser placed it
(``tremorsim.browser``)."""
from __future__ import annotations

import argparse
from pathlib import Path

FIGURES = {"fig-suppression": "report_suppression.png", "fig-counter_torque": "report_counter_torque.png"}


def main(argv: list[str] | None = None) -> int:
    from tremorsim.browser import figure_screenshots, screenshot

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("page", type=Path, help="a report.html")
    parser.add_argument("--out", type=Path, default=Path("docs"), help="folder of the PNGs (default docs)")
    args = parser.parse_args(argv)
    written = [screenshot(args.page, args.out / "report_first_screen.png")]
    written += figure_screenshots(args.page, {anchor: args.out / name for anchor, name in FIGURES.items()}).values()
    for path in written:
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
