"""qft shape in a real browser: headless Chromium from Debian's packages, driven by Selenium.

Nothing is downloaded: the driver is /usr/bin/chromedriver given explicitly (Selenium Manager is skipped)
and SE_OFFLINE is set.  ``.ci/run`` installs ``chromium`` and ``chromium-driver`` when they are missing;
without them (or without the ``[test]`` extra's selenium and bokeh) these tests skip.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import urllib.request

import pytest

pytest.importorskip("bokeh")
webdriver = pytest.importorskip("selenium.webdriver")

from selenium.common.exceptions import WebDriverException  # noqa: E402
from selenium.webdriver.chrome.service import Service  # noqa: E402
from selenium.webdriver.common.actions.action_builder import ActionBuilder  # noqa: E402
from selenium.webdriver.common.keys import Keys  # noqa: E402
from selenium.webdriver.support.ui import WebDriverWait  # noqa: E402

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMEDRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"
needs_browser = pytest.mark.skipif(not (os.path.exists(CHROMIUM) and os.path.exists(CHROMEDRIVER)),
                                   reason="Debian's chromium and chromium-driver are not installed")
WAIT_S = 30

#: Elements by CSS selector through every shadow root (Bokeh renders each widget in one).
DEEP = """
const sel = arguments[0]; const out = [];
const walk = (n) => { n.querySelectorAll(sel).forEach(e => out.push(e));
  n.querySelectorAll('*').forEach(e => { if (e.shadowRoot) walk(e.shadowRoot); }); };
walk(document); return out;"""
#: Text of a Bokeh Div (its markup lives in the host's shadow root).
TEXT = """const h = arguments[0]; const r = h.shadowRoot || h;
return Array.from(r.children).filter(c => !['STYLE', 'LINK'].includes(c.tagName)).map(c => c.textContent).join('');"""
#: A named ColumnDataSource's x, y, label columns as the page holds them.
SOURCE = """for (const m of Bokeh.documents[0].all_models) {
  if (m.name === arguments[0])
    return {x: Array.from(m.data.x), y: Array.from(m.data.y), label: Array.from(m.data.label)}; }
return null;"""
#: Viewport pixel of a Nichols-chart point (phase deg, dB).
SCREEN = """const [x, y] = [arguments[0], arguments[1]]; let pv = null;
for (const v of Bokeh.index.all_views()) { if (v.model.name === 'nichols' && v.frame) { pv = v; } }
const r = pv.canvas_view.el.getBoundingClientRect();
return [pv.frame.x_scale.compute(x) + r.left, pv.frame.y_scale.compute(y) + r.top];"""
#: The nominal loop's magnitudes as the page holds them.
LOOP_Y = """
const doc = Bokeh.documents[0];
for (const m of doc.all_models) { if (m.name === 'loop') return Array.from(m.data.y); }
return null;"""


@pytest.fixture(scope="module")
def browser():
    os.environ["SE_OFFLINE"] = "true"
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              "--window-size=1720,1040", "--force-device-scale-factor=1"):
        opts.add_argument(a)
    try:
        d = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    except WebDriverException as exc:     # pragma: no cover - a broken browser install
        pytest.skip(f"headless Chromium did not start: {exc.msg}")
    yield d
    d.quit()


def deep(d, selector):
    return d.execute_script(DEEP, selector)


def one(d, selector):
    found = WebDriverWait(d, WAIT_S).until(lambda d: deep(d, selector))
    return found[0]


def inner(d, host_selector, selector):
    """An element inside the shadow root of the first host matching ``host_selector``."""
    host = one(d, host_selector)
    return WebDriverWait(d, WAIT_S).until(lambda d: d.execute_script(
        "return arguments[0].shadowRoot.querySelector(arguments[1]);", host, selector))


def text(d, host_selector):
    return d.execute_script(TEXT, one(d, host_selector))


def margins(d):
    """``{omega: (margin, needed)}`` read off the page's margins table."""
    rows = d.execute_script("""
        const h = arguments[0];
        return Array.from(h.shadowRoot.querySelectorAll('tr[data-omega]')).map(
            r => Array.from(r.querySelectorAll('td')).map(c => c.textContent));""", one(d, ".qft-margins"))
    return {float(r[0]): (r[3], r[4]) for r in rows}


def type_into(d, host_selector, value):
    box = inner(d, host_selector, "input")
    old = box.get_attribute("value") or ""
    # erase by keys, then type (clear() would commit an empty value first)
    box.send_keys(Keys.END + Keys.BACKSPACE * len(old) + value + Keys.ENTER)


def visible_rows(d):
    """The controller's editing rows on show (the page keeps a pool of rows and hides the unused ones)."""
    return [r for r in deep(d, ".qft-controller-row") if r.is_displayed()]


def click(d, host_selector):
    inner(d, host_selector, "button").click()


def not_blank(png_path):
    import matplotlib.image as mpimg

    img = mpimg.imread(png_path)[..., :3]
    nonwhite = (img < 0.95).any(axis=2).mean()
    return img.shape[0] > 500 and img.shape[1] > 800 and nonwhite > 0.03 and float(img.std()) > 0.05, nonwhite


@needs_browser
def test_shape_page_end_to_end(browser, tmp_path):
    from qft.shape.server import ShapeServer
    from qft_cli.main import run

    spec = tmp_path / "pitch.yaml"
    shutil.copy("specs/pitch.yaml", spec)
    pages: list = []
    srv = ShapeServer(str(spec), pages=pages)
    srv.start_in_thread()
    try:
        d = browser
        d.get(srv.url)
        # BokehJS comes from this server, nothing from elsewhere
        srcs = d.execute_script("return Array.from(document.scripts).map(s => s.src).filter(s => s);")
        assert srcs and all(s.startswith(f"http://127.0.0.1:{srv.port}/static/") for s in srcs)
        WebDriverWait(d, WAIT_S).until(lambda d: len(margins(d)) == 10)
        before = margins(d)
        assert before[20.0] == ("-3.61", "+3.61")                  # eq. 20 misses 20 rad/s by 3.61 dB
        y0 = d.execute_script(LOOP_Y)
        assert y0 and len(y0) > 100

        # the gain by typing: 2.6 -> 4.4 (+5.57 dB) clears 20 rad/s; the loop moves up by that much
        assert inner(d, ".qft-controller-0-f0", "input").get_attribute("value") == "2.6"
        type_into(d, ".qft-controller-0-f0", "4.4")
        WebDriverWait(d, WAIT_S).until(lambda d: margins(d)[20.0] != before[20.0])
        after = margins(d)
        assert float(after[20.0][0]) > 0 and after[20.0][1] == "+0.00"
        y1 = WebDriverWait(d, WAIT_S).until(
            lambda d: (lambda y: y if y[5] != y0[5] else None)(d.execute_script(LOOP_Y)))
        shift = 20 * math.log10(4.4 / 2.6)
        assert all(abs((b - a) - shift) < 1e-6 for a, b in zip(y0, y1) if a is not None and b is not None)

        # a bad value: a message in the page, nothing changes, the server keeps serving
        type_into(d, ".qft-controller-0-f0", "4.4*(")
        WebDriverWait(d, WAIT_S).until(lambda d: "controller[0] k:" in text(d, ".qft-status"))
        assert margins(d) == after

        # add a real zero, then undo it
        n_rows = len(visible_rows(d))
        click(d, ".qft-add-controller")
        WebDriverWait(d, WAIT_S).until(lambda d: len(visible_rows(d)) == n_rows + 1)
        with_zero = text(d, ".qft-summary")
        assert with_zero.count("(s/") == 4
        click(d, ".qft-undo")
        WebDriverWait(d, WAIT_S).until(lambda d: len(visible_rows(d)) == n_rows)
        assert text(d, ".qft-summary").count("(s/") == 3 and margins(d) == after

        # drag the zero at 4.25 rad/s along the loop onto the loop's 10 rad/s point, then undo
        h, p = d.execute_script(SOURCE, "handles"), d.execute_script(SOURCE, "points")
        k = h["label"].index("3:real_zero")
        j = [lab.split()[0] for lab in p["label"]].index("10")
        x0, y0 = d.execute_script(SCREEN, h["x"][k], h["y"][k])
        x1, y1 = d.execute_script(SCREEN, p["x"][j], p["y"][j])
        ab = ActionBuilder(d)
        ab.pointer_action.move_to_location(int(x0), int(y0))
        ab.pointer_action.pointer_down()
        for f in (0.25, 0.5, 0.75, 1.0):
            ab.pointer_action.move_to_location(int(x0 + f * (x1 - x0)), int(y0 + f * (y1 - y0)))
        ab.pointer_action.pointer_up()
        ab.perform()
        WebDriverWait(d, WAIT_S).until(lambda d: "drag controller[3]: ok" in text(d, ".qft-status"))
        w = float(inner(d, ".qft-controller-3-f0", "input").get_attribute("value"))
        assert 9.0 < w < 11.0, w                  # within the pixel rounding of the 10 rad/s point
        click(d, ".qft-undo")
        WebDriverWait(d, WAIT_S).until(
            lambda d: inner(d, ".qft-controller-3-f0", "input").get_attribute("value") == "4.25348")
        assert margins(d) == after

        # the dense check: a verdict and the worst points marked
        click(d, ".qft-dense")
        WebDriverWait(d, WAIT_S).until(lambda d: re.search(r"dense check.*(PASS|FAIL)", text(d, ".qft-verdict")))
        page_verdict = re.search(r"(PASS|FAIL)", text(d, ".qft-verdict")).group(1)

        # save under a typed name in the spec's folder; qft check judges the file as the page did
        type_into(d, ".qft-save-name", "shaped.yaml")
        click(d, ".qft-save")
        WebDriverWait(d, WAIT_S).until(lambda d: "qft check on it" in text(d, ".qft-verdict"))
        saved = tmp_path / "shaped.yaml"
        assert saved.is_file()
        m = re.search(r"qft check on it: (PASS|FAIL)", text(d, ".qft-verdict"))
        assert m and m.group(1) == page_verdict
        assert run(["check", str(saved)]) == (0 if page_verdict == "PASS" else 1)
        assert sorted(p.name for p in tmp_path.iterdir()) == ["pitch.yaml", "shaped.yaml"]

        png = tmp_path / "shape.png"
        d.save_screenshot(str(png))
        ok, share = not_blank(png)
        assert ok, f"the screenshot looks blank ({share:.1%} non-white pixels)"
        keep = os.environ.get("QFT_SHAPE_SCREENSHOT")
        if keep:                          # for a person to look at (the README's picture is made so)
            shutil.copy(png, keep)
        assert pages and pages[0].timings_ms["edit"] < 5000
    finally:
        srv.stop()


@needs_browser
def test_websocket_origin_is_checked(tmp_path):
    """A websocket from another origin is refused at the handshake; the served origin is let through."""
    import asyncio

    from tornado.httpclient import HTTPClientError, HTTPRequest
    from tornado.websocket import websocket_connect

    from qft.shape.server import ShapeServer

    srv = ShapeServer("specs/pitch.yaml")
    srv.start_in_thread()
    try:
        assert srv.server.address == "127.0.0.1"
        ws = f"ws://127.0.0.1:{srv.port}/shape/ws"

        async def attempt(origin):
            req = HTTPRequest(ws, headers={"Origin": origin})
            try:
                conn = await websocket_connect(req)
            except HTTPClientError as exc:
                return exc.code
            conn.close()
            return 101

        assert asyncio.run(attempt("http://evil.example")) == 403
        assert asyncio.run(attempt(f"http://127.0.0.1:{srv.port}.evil.example")) == 403
        assert asyncio.run(attempt(f"http://127.0.0.1:{srv.port}")) != 403
    finally:
        srv.stop()


@needs_browser
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_cli_serves_and_stops_cleanly_on_a_signal(sig):
    proc = subprocess.Popen([sys.executable, "-c", "from qft_cli.main import main; main()", "shape",
                             "specs/pitch.yaml", "--no-browser"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        line = proc.stdout.readline()
        m = re.search(r"(http://127\.0\.0\.1:\d+/shape)", line)
        assert m, line + proc.stderr.read()
        with urllib.request.urlopen(m.group(1), timeout=WAIT_S) as r:
            assert r.status == 200 and b"bokeh" in r.read()
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=WAIT_S)
        assert proc.returncode == 0, err
        assert "stopped" in out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    time.sleep(0)
