"""The web page in a real browser: Debian's chromium (package `chromium`),
driven by Playwright with the system executable (no browser download). A
photo dropped on the page ends with the pose drawn on the map; a file that is
not a photo ends with its reason shown."""

import base64
import shutil
from pathlib import Path

import pytest

from serving import published, server, tiny_results  # noqa: F401 - fixtures

CHROMIUM = next((p for p in ("/usr/bin/chromium", "/usr/lib/chromium/chromium") if Path(p).exists()), None)
TIMEOUT_MS = 90_000

pytestmark = pytest.mark.skipif(CHROMIUM is None and shutil.which("chromium") is None,
                                reason="Debian's chromium is not installed (workflow/envs/debian-packages.txt)")


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM or shutil.which("chromium"), headless=True,
                                             args=["--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage"])
        try:
            yield browser
        finally:
            browser.close()


DROP = """([name, type, data]) => {
  const bytes = Uint8Array.from(atob(data), (c) => c.charCodeAt(0));
  const transfer = new DataTransfer();
  transfer.items.add(new File([bytes], name, { type }));
  const zone = document.getElementById("drop");
  zone.dispatchEvent(new DragEvent("dragover", { dataTransfer: transfer, bubbles: true, cancelable: true }));
  zone.dispatchEvent(new DragEvent("drop", { dataTransfer: transfer, bubbles: true, cancelable: true }));
}"""


def drop(page, name, mime, data: bytes):
    page.evaluate(DROP, [name, mime, base64.b64encode(data).decode()])


def blue_pixels(page, canvas: str) -> int:
    """Pixels of the pose colour (#1e88e5) on a canvas."""
    return page.evaluate("""(id) => {
      const c = document.getElementById(id), d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
      let n = 0;
      for (let i = 0; i < d.length; i += 4) if (d[i] === 30 && d[i + 1] === 136 && d[i + 2] === 229) n++;
      return n;
    }""", canvas)


def test_dropped_photo_ends_with_a_pose_drawn(browser, server, tiny_results):
    page = browser.new_page()
    errors = []
    page.on("pageerror", lambda err: errors.append(str(err)))
    try:
        page.goto(server + "/", timeout=TIMEOUT_MS)
        page.wait_for_selector("#scene option[value='tiny']", state="attached", timeout=TIMEOUT_MS)
        page.wait_for_selector("body[data-state='ready']", timeout=TIMEOUT_MS)
        assert blue_pixels(page, "map") == 0
        photo = sorted((tiny_results / "data" / "queries").glob("*.jpg"))[0]
        drop(page, photo.name, "image/jpeg", photo.read_bytes())
        page.wait_for_selector("body[data-state='pose-drawn'], body[data-state='error']", timeout=TIMEOUT_MS)
        assert page.inner_text("#status").startswith("Registered"), page.inner_text("#status")
        assert blue_pixels(page, "map") > 50  # the estimated pose on the top-down view
        assert "inliers" in page.inner_text("#status")
        # Not a photo: the reason is shown.
        drop(page, "notes.jpg", "image/jpeg", b"this is not a photo")
        page.wait_for_selector("body[data-state='error']", timeout=TIMEOUT_MS)
        assert "not a JPEG or PNG" in page.inner_text("#status")
        assert not errors, errors
    finally:
        page.close()
