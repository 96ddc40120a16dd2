#!/usr/bin/env python3
"""The web monitor in a real browser: headless Chromium (Debian's chromium and chromium-driver) driven by
Selenium, pointed at /usr/bin/chromedriver so nothing is downloaded, against a real coordinator
(--web-listen) and two real workers from target/debug on 127.0.0.1.

Checks: a wrong token is refused; the right one lists the job; while it runs the filled-tile count grows and
the preview canvas's pixels change; when it is done the canvas matches the finished PNG reduced by the same box
filter (Pillow's Image.reduce) within a mean difference of 1 code and a largest of 2 (rounding), and a different
image does not; cancelling and pausing from the page take effect on the farm; a worker killed mid-job is shown
lost. Screenshots go to target/web-monitor/.

Usage: tests/web/run.py [TARGET_DIR]   (default target/debug; run from the repository root or anywhere)
"""
import io
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request

os.environ["SE_OFFLINE"] = "true"  # Selenium Manager must never go to the network.
from PIL import Image, ImageChops  # noqa: E402
from selenium import webdriver  # noqa: E402
from selenium.webdriver.chrome.service import Service  # noqa: E402
from selenium.common.exceptions import StaleElementReferenceException  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BIN = os.path.abspath(sys.argv[1]) if len(sys.argv) > 1 else os.path.join(ROOT, "target", "debug")
SHOTS = os.path.join(ROOT, "target", "web-monitor")
SCENE = os.path.join(ROOT, "core", "assets", "default-scene", "scene.toml")
TOKEN = "browser-test-token"
TIMEOUT = 90
# The preview against the PNG reduced by the same filter: rounding may differ by a code per channel.
MEAN_TOLERANCE, MAX_TOLERANCE = 1.0, 2


def fail(message):
    print(f"web test: FAILED: {message}", file=sys.stderr)
    sys.exit(1)


def wait(what, condition, timeout=TIMEOUT, period=0.2):
    """Polls `condition` until it returns something true. The page redraws its tables as events arrive, so an
    element found a moment ago may be gone: that try counts as not yet."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        try:
            value = condition()
        except StaleElementReferenceException:
            value = None
        if value:
            return value
        time.sleep(period)
    fail(f"timed out waiting for {what}")


def click(driver, what, by, selector):
    """Clicks the element `selector` names, found afresh on each try (the page may redraw it in between)."""
    def clicked():
        driver.find_element(by, selector).click()
        return True
    wait(what, clicked)


class Farm:
    """A coordinator with --web-listen and its workers; everything is killed at exit."""

    def __init__(self, tmp):
        self.tmp, self.workers = tmp, []
        log = open(os.path.join(tmp, "coordinator.log"), "w")
        self.coordinator = subprocess.Popen(
            [os.path.join(BIN, "farm-coordinator"), "--listen", "127.0.0.1:0", "--web-listen", "127.0.0.1:0",
             "--token", TOKEN, "--lease-timeout-ms", "2000"],
            stdout=subprocess.PIPE, stderr=log, text=True)
        self.address = self.coordinator.stdout.readline().split()[-1]
        self.web = self.coordinator.stdout.readline().split()[-1]
        if not self.web.startswith("http://"):
            fail(f"no web monitor address: {self.web!r}")

    def add_worker(self, name):
        log = open(os.path.join(self.tmp, f"{name}.log"), "w")
        worker = subprocess.Popen(
            [os.path.join(BIN, "farm-worker"), "--coordinator", f"http://{self.address}", "--token", TOKEN,
             "--threads", "1", "--name", name], stdout=subprocess.DEVNULL, stderr=log)
        self.workers.append(worker)
        return worker

    def farm(self, *args):
        command = [os.path.join(BIN, "farm"), *args, "--coordinator", f"http://{self.address}", "--token", TOKEN]
        done = subprocess.run(command, capture_output=True, text=True, timeout=TIMEOUT)
        if done.returncode != 0:
            fail(f"farm {' '.join(args)}: {done.stderr}")
        return done.stdout.strip()

    def submit(self, *args):
        return int(self.farm("submit", SCENE, "--detach", "-o", os.path.join(self.tmp, "x.png"),
                             "--submitter", "tester@browser", *args).split("@")[0])

    def api(self, path, method="GET"):
        request = urllib.request.Request(self.web.rstrip("/") + path, method=method,
                                         headers={"Authorization": f"Bearer {TOKEN}"})
        with urllib.request.urlopen(request, timeout=30) as response:
            body = response.read()
            return json.loads(body) if response.headers.get("content-type") == "application/json" else body

    def close(self):
        for process in [*self.workers, self.coordinator]:
            if process.poll() is None:
                process.kill()
                process.wait()


def canvas_pixels(driver):
    """The preview canvas's RGBA as (width, height, bytes), read with getImageData."""
    width, height, data = driver.execute_script(
        "const c = document.getElementById('preview');"
        "const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;"
        "return [c.width, c.height, Array.from(d)];")
    return width, height, bytes(data)


def differences(expected, width, height, rgba):
    actual = Image.frombytes("RGBA", (width, height), rgba).convert("RGB")
    if actual.size != expected.size:
        return float("inf"), 255
    diff = ImageChops.difference(actual, expected)
    flat = diff.tobytes()
    return sum(flat) / len(flat), max(flat)


def text(driver, element_id):
    return driver.find_element(By.ID, element_id).text


def main():
    for binary in ["farm-coordinator", "farm-worker", "farm"]:
        if not os.access(os.path.join(BIN, binary), os.X_OK):
            fail(f"{binary} is not built in {BIN}")
    os.makedirs(SHOTS, exist_ok=True)
    tmp = tempfile.mkdtemp(prefix="farm-web-")
    farm = Farm(tmp)
    options = webdriver.ChromeOptions()
    options.binary_location = shutil.which("chromium") or "/usr/bin/chromium"
    for argument in ["--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1400,1100",
                     "--disable-gpu", "--no-first-run", "--disable-extensions"]:
        options.add_argument(argument)
    driver = webdriver.Chrome(service=Service(executable_path="/usr/bin/chromedriver"), options=options)
    try:
        run(driver, farm)
    finally:
        driver.quit()
        farm.close()
    print("web test: passed (screenshots in target/web-monitor/)")


def run(driver, farm):
    # A job big enough to watch fill in (and reduced by 2 for its preview): 640x480 in 8-pixel tiles, 25 spp.
    job = farm.submit("--width", "640", "--height", "480", "--tile", "8", "--spp", "25")
    driver.get(farm.web)
    # A wrong token is refused, and nothing of the farm is shown.
    wait("the token prompt", lambda: driver.find_element(By.ID, "token-input").is_displayed())
    driver.find_element(By.ID, "token-input").send_keys("not-the-token")
    driver.find_element(By.ID, "token-submit").click()
    wait("the refusal", lambda: "refused" in text(driver, "token-error"))
    if driver.find_element(By.ID, "monitor").is_displayed():
        fail("the monitor is shown after a wrong token")
    if TOKEN in driver.current_url:
        fail("the token is in the URL")
    driver.save_screenshot(os.path.join(SHOTS, "refused.png"))
    # The right one lists the job.
    driver.find_element(By.ID, "token-input").send_keys(TOKEN)
    driver.find_element(By.ID, "token-submit").click()
    wait("the job listed", lambda: driver.find_elements(By.CSS_SELECTOR, f"#jobs tr[data-job='{job}']"))
    if driver.execute_script("return sessionStorage.getItem('tilefarm-token')") != TOKEN:
        fail("the token is not kept in sessionStorage")
    click(driver, "a click on the job's row", By.CSS_SELECTOR, f"#jobs tr[data-job='{job}']")
    wait("the job's panel", lambda: text(driver, "job-id") == str(job))
    # While it runs the filled count grows and the canvas changes.
    farm.add_worker("browser-worker-a")
    farm.add_worker("browser-worker-b")
    wait("tiles filling in", lambda: int(text(driver, "filled") or 0) > 0)
    first_count, first_pixels = int(text(driver, "filled")), canvas_pixels(driver)[2]
    wait("more tiles", lambda: int(text(driver, "filled")) > first_count + 5)
    if canvas_pixels(driver)[2] == first_pixels:
        fail("the canvas did not change while tiles arrived")
    driver.save_screenshot(os.path.join(SHOTS, "running.png"))
    # A worker killed mid-job is shown lost.
    victim = farm.workers[0]
    victim.send_signal(signal.SIGKILL)
    victim.wait()
    wait("the killed worker shown lost", lambda: any(
        cell.text == "lost" for cell in driver.find_elements(By.CSS_SELECTOR, "#workers td.state")))
    driver.save_screenshot(os.path.join(SHOTS, "lost-worker.png"))
    # Done: the canvas is the PNG reduced by the same filter, and not a different image.
    wait("the job done", lambda: farm.api(f"/api/jobs/{job}")["state"] == "done", timeout=240)
    total = farm.api(f"/api/jobs/{job}")["tiles_total"]
    wait("every tile filled", lambda: text(driver, "filled") == str(total))
    png = Image.open(io.BytesIO(farm.api(f"/api/jobs/{job}/image"))).convert("RGB")
    factor = farm.api(f"/api/jobs/{job}")["preview"]["factor"]
    expected = png.reduce(factor) if factor > 1 else png

    def matches():
        mean, largest = differences(expected, *canvas_pixels(driver))
        return (mean, largest) if mean <= MEAN_TOLERANCE and largest <= MAX_TOLERANCE else None

    mean, largest = wait("the preview to match the PNG", matches, timeout=30)
    other = Image.new("RGB", expected.size, (128, 64, 32))
    other_mean, _ = differences(other, *canvas_pixels(driver))
    if other_mean <= MEAN_TOLERANCE:
        fail("a different image also matches the preview")
    shifted = ImageChops.offset(expected, 7, 3)
    shifted_mean, _ = differences(shifted, *canvas_pixels(driver))
    if shifted_mean <= MEAN_TOLERANCE:
        fail("the image shifted by a few pixels also matches the preview")
    print(f"web test: preview vs PNG: mean {mean:.3f}, max {largest} (different image: mean {other_mean:.1f}, "
          f"shifted: {shifted_mean:.1f})")
    driver.save_screenshot(os.path.join(SHOTS, "done.png"))
    # Pausing from the page holds the job; resuming lets it go on; cancelling ends it.
    second = farm.submit("--width", "640", "--height", "480", "--tile", "8", "--spp", "25")
    wait("the second job listed", lambda: driver.find_elements(By.CSS_SELECTOR, f"#jobs tr[data-job='{second}']"))
    click(driver, "a click on the second job's row", By.CSS_SELECTOR, f"#jobs tr[data-job='{second}']")
    wait("the second job's panel", lambda: text(driver, "job-id") == str(second))
    wait("the second job running", lambda: farm.api(f"/api/jobs/{second}")["tiles_done"] > 0)
    wait("the pause button", lambda: driver.find_element(By.ID, "pause").is_enabled())
    driver.find_element(By.ID, "pause").click()
    wait("the farm to pause the job", lambda: farm.api(f"/api/jobs/{second}")["paused"])
    time.sleep(1.0)
    held = farm.api(f"/api/jobs/{second}")["tiles_done"]
    time.sleep(2.0)
    if farm.api(f"/api/jobs/{second}")["tiles_done"] != held:
        fail("tiles were still rendered after pausing from the page")
    if "paused" not in farm.farm("jobs"):
        fail("farm jobs does not show the job paused")
    wait("the page to show it paused", lambda: text(driver, "job-state") == "paused")
    driver.save_screenshot(os.path.join(SHOTS, "paused.png"))
    wait("the cancel button", lambda: driver.find_element(By.ID, "cancel").is_enabled())
    driver.find_element(By.ID, "cancel").click()
    wait("the farm to cancel the job", lambda: farm.api(f"/api/jobs/{second}")["state"] == "cancelled")
    wait("the page to show it cancelled", lambda: text(driver, "job-state") == "cancelled")
    # Back to the finished job for the README's screenshot.
    click(driver, "a click on the first job's row", By.CSS_SELECTOR, f"#jobs tr[data-job='{job}']")
    wait("the first job again", lambda: text(driver, "job-id") == str(job))
    wait("its preview", matches, timeout=30)
    driver.save_screenshot(os.path.join(SHOTS, "monitor.png"))


if __name__ == "__main__":
    main()
