"""Take docs/render-report.png: a report page opened in headless Chromium (Debian's package, via Playwright).

Usage: ``python docs/report_screenshot.py REPORT_DIR/index.html docs/render-report.png``; the page in
the README came from the batch shown in its "Golden checks" section (two failures, a missing
baseline and an unreadable file among nine assets).
"""

import shutil
import sys
from pathlib import Path

from playwright.sync_api import sync_playwright


def main(page_path, out):
    browser_path = shutil.which("chromium") or shutil.which("chromium-browser")
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=browser_path, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1000, "height": 1100})
        page.goto(Path(page_path).resolve().as_uri())
        page.wait_for_load_state("load")
        page.screenshot(path=out)
        browser.close()


if __name__ == "__main__":
    main(*sys.argv[1:3])
