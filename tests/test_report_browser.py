"""The report in real headless Chromium: loads offline with no console errors and no network
requests, tables hold the expected cells, plots are rendered, the wheel selector works, and a
screenshot is written to test-artifacts/.

Chromium is driven over the DevTools protocol on a pipe (``--remote-debugging-pipe``: JSON
messages separated by NUL bytes on file descriptors 3 and 4), which needs nothing but the
Debian ``chromium`` package: no driver download, no websocket library.
"""

from __future__ import annotations

import base64
import json
import os
import queue
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from report_fixtures import FixtureSpec, write_run

from testbench.compare import finish_comparison
from testbench.report import finish_run
from testbench.report.figures import fmt_value

ROOT = Path(__file__).resolve().parents[1]
ARTIFACTS = ROOT / "test-artifacts"
CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium" if Path("/usr/bin/chromium").exists() else None)
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-extensions",
    "--disable-default-apps",
    "--hide-scrollbars",
    "--mute-audio",
    "--remote-debugging-pipe",
]

pytestmark = pytest.mark.browser


class CDPError(RuntimeError):
    """A DevTools command failed or timed out."""


class Chromium:
    """Minimal DevTools-protocol client over Chromium's debugging pipe.

    Parameters
    ----------
    binary : str
        Path of the chromium executable.
    """

    def __init__(self, binary: str) -> None:
        self.profile = tempfile.mkdtemp(prefix="fxbench-chromium-")
        to_child_r, self._to_child = os.pipe()
        self._from_child, from_child_w = os.pipe()

        def wire() -> None:  # runs in the child: the pipe ends become fds 3 (in) and 4 (out)
            # copy first: dup2(fd, fd) would keep close-on-exec, and the ends may sit on 3/4
            a, b = os.dup(to_child_r), os.dup(from_child_w)
            os.dup2(a, 3)
            os.dup2(b, 4)

        # os.pipe fds are non-inheritable (PEP 446); only the dup2 copies reach chromium
        self.proc = subprocess.Popen(
            [binary, *FLAGS, f"--user-data-dir={self.profile}", "about:blank"],
            preexec_fn=wire,
            close_fds=False,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        os.close(to_child_r)
        os.close(from_child_w)
        self._next_id = 0
        self._replies: dict[int, dict] = {}
        self._cond = threading.Condition()
        self.events: queue.Queue[dict] = queue.Queue()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self.session: str | None = None

    def _read(self) -> None:
        buf = b""
        while True:
            try:
                chunk = os.read(self._from_child, 1 << 16)
            except OSError:
                break
            if not chunk:
                break
            buf += chunk
            while b"\0" in buf:
                raw, buf = buf.split(b"\0", 1)
                msg = json.loads(raw)
                if "id" in msg:
                    with self._cond:
                        self._replies[msg["id"]] = msg
                        self._cond.notify_all()
                else:
                    self.events.put(msg)

    def send(self, method: str, params: dict | None = None, session: bool = True, timeout: float = 30.0) -> dict:
        """Send one command and wait for its result."""
        self._next_id += 1
        msg: dict[str, Any] = {"id": self._next_id, "method": method, "params": params or {}}
        if session and self.session:
            msg["sessionId"] = self.session
        os.write(self._to_child, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout
        with self._cond:
            while msg["id"] not in self._replies:
                left = deadline - time.monotonic()
                if left <= 0 or self.proc.poll() is not None:
                    raise CDPError(f"{method}: no reply within {timeout} s")
                self._cond.wait(min(left, 0.5))
            reply = self._replies.pop(msg["id"])
        if "error" in reply:
            raise CDPError(f"{method}: {reply['error']}")
        return reply.get("result", {})

    def open_page(self, width: int = 1280, height: int = 900) -> None:
        """Create a page target, attach to it and enable the domains the tests watch."""
        target = self.send("Target.createTarget", {"url": "about:blank"}, session=False)
        att = self.send("Target.attachToTarget", {"targetId": target["targetId"], "flatten": True}, session=False)
        self.session = att["sessionId"]
        for domain in ("Page", "Runtime", "Log", "Network"):
            self.send(f"{domain}.enable")
        self.send(
            "Emulation.setDeviceMetricsOverride",
            {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False},
        )

    def navigate(self, url: str, timeout: float = 60.0) -> list[dict]:
        """Load a URL, wait for its load event; returns every event seen meanwhile."""
        self.drain()
        self.send("Page.navigate", {"url": url})
        seen, deadline = [], time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                ev = self.events.get(timeout=0.5)
            except queue.Empty:
                continue
            seen.append(ev)
            if ev.get("method") == "Page.loadEventFired":
                time.sleep(0.3)  # let late console messages arrive
                return seen + self.drain()
        raise CDPError(f"{url}: no load event within {timeout} s")

    def drain(self) -> list[dict]:
        """Events queued so far."""
        out = []
        while True:
            try:
                out.append(self.events.get_nowait())
            except queue.Empty:
                return out

    def evaluate(self, expression: str) -> Any:
        """Evaluate JavaScript in the page and return its JSON value."""
        res = self.send("Runtime.evaluate", {"expression": expression, "returnByValue": True})
        if "exceptionDetails" in res:
            raise CDPError(f"evaluate {expression[:60]!r}: {res['exceptionDetails']}")
        return res["result"].get("value")

    def screenshot(self, path: Path, clip: dict | None = None) -> None:
        """Write a PNG of the page (or of a clip rectangle in CSS px)."""
        params: dict[str, Any] = {"format": "png", "captureBeyondViewport": True}
        if clip:
            params["clip"] = {**clip, "scale": 1}
        data = self.send("Page.captureScreenshot", params)["data"]
        path.write_bytes(base64.b64decode(data))

    def close(self) -> None:
        """Close the browser and remove its profile."""
        try:
            self.send("Browser.close", session=False, timeout=5)
        except (CDPError, OSError):
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        for fd in (self._to_child, self._from_child):
            try:
                os.close(fd)
            except OSError:
                pass
        shutil.rmtree(self.profile, ignore_errors=True)


def problems_in(events: list[dict], page_url: str) -> tuple[list[str], list[str]]:
    """Console errors/warnings and network requests other than the page itself."""
    console, network = [], []
    for ev in events:
        method, p = ev.get("method"), ev.get("params", {})
        if method == "Runtime.consoleAPICalled" and p.get("type") in ("error", "warning", "assert"):
            console.append(json.dumps(p.get("args")))
        elif method == "Runtime.exceptionThrown":
            console.append(json.dumps(p.get("exceptionDetails")))
        elif method == "Log.entryAdded" and p["entry"].get("level") in ("error", "warning"):
            console.append(p["entry"].get("text", ""))
        elif method == "Network.requestWillBeSent":
            url = p["request"]["url"]
            if url != page_url:
                network.append(url)
    return console, network


@pytest.fixture(scope="module")
def browser():
    """A headless Chromium; missing Chromium fails under CI=true instead of skipping."""
    if CHROMIUM is None:
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail("chromium not found (CI=true): install Debian's chromium package")
        pytest.skip("chromium not installed (install Debian's chromium package)")
    b = Chromium(CHROMIUM)
    try:
        b.open_page()
        yield b
    finally:
        b.close()


@pytest.fixture(scope="module")
def fixture_report(tmp_path_factory) -> Path:
    """index.html of a synthetic run directory (test data)."""
    spec = FixtureSpec(
        cell_errors={("jturn", "noise"): {"cffsir": (3.0, 5.0)}},
        criteria_toml='[[criteria]]\nmetric = "mae"\nmethod = "cffsir"\nbetter_than = "csir"\n',
    )
    return finish_run(write_run(tmp_path_factory.mktemp("browser"), spec)).index_html


def load(browser: Chromium, index: Path) -> tuple[list[str], list[str]]:
    url = index.resolve().as_uri()
    events = browser.navigate(url)
    return problems_in(events, url)


JS_TABLE = """JSON.stringify(Array.from(document.querySelectorAll('#%s tr')).map(
  tr => Array.from(tr.children).map(c => c.textContent.trim().replace(/\\s+/g, ' '))))"""

JS_PLOTS = """JSON.stringify(Array.from(document.querySelectorAll('svg.plot')).map(svg => {
  const r = svg.getBoundingClientRect();
  const paths = Array.from(svg.querySelectorAll('path'));
  const visible = r.width > 0 && r.height > 0;
  return {visible: visible, width: r.width, height: r.height, paths: paths.length,
          drawn: visible ? paths.filter(p => p.getBBox().width > 0).length : 0};
}))"""


def test_fixture_report_loads_offline_without_console_errors(browser, fixture_report):
    console, network = load(browser, fixture_report)
    assert console == []
    assert network == []
    assert browser.evaluate("document.title").startswith("fxbench report")


def test_fixture_report_tables_and_plots(browser, fixture_report):
    load(browser, fixture_report)
    rows = json.loads(browser.evaluate(JS_TABLE % "summary-jturn"))
    m = pd.read_csv(fixture_report.parent / "metrics.csv")
    row = m[
        (m.manoeuvre == "jturn")
        & (m.case == "clean")
        & (m.method == "cffsir")
        & (m.wheel == "mean")
        & (m.metric == "mae")
    ]
    assert rows[2][:3] == ["without noise or interference", "CFF-SIR", fmt_value(float(row.value.iloc[0]))]
    assert rows[2][-2:] == ["0.9337", "0.4377"]
    plots = json.loads(browser.evaluate(JS_PLOTS))
    # index.html draws wheel FL of the 6 four-wheel validation cells and the single wheel of
    # the 3 dynamometer validation cells and the 3 identification cells: every one shown
    assert len(plots) == 6 + 3 + 3
    assert all(p["visible"] for p in plots)
    assert all(p["drawn"] == p["paths"] > 0 for p in plots)
    assert all(p["width"] > 600 for p in plots)


JS_LINKS = """JSON.stringify(Array.from(document.querySelectorAll('p.wheels a')).map(
  a => ({href: a.getAttribute('href'), url: a.href, cell: a.dataset.cell})))"""


def test_cell_pages_draw_every_wheel(browser, fixture_report):
    load(browser, fixture_report)
    links = json.loads(browser.evaluate(JS_LINKS))
    # a page per four-wheel cell (one plant variant: the others are drawn whole), relative links
    assert len(links) == 6
    assert all(not ln["href"].startswith(("/", "file:", "http")) for ln in links)
    assert all(ln["cell"].startswith(("jturn", "sine_steering")) for ln in links)
    for link in links[:2]:
        console, network = problems_in(browser.navigate(link["url"]), link["url"])
        assert console == [] and network == []
        plots = json.loads(browser.evaluate(JS_PLOTS))
        assert len(plots) == 4 and all(p["visible"] and p["drawn"] == p["paths"] > 0 for p in plots)
        wheels = json.loads(
            browser.evaluate(
                "JSON.stringify(Array.from(document.querySelectorAll('figure')).map(f => f.dataset.wheel))"
            )
        )
        assert wheels == ["FL", "FR", "RL", "RR"]
        back = browser.evaluate("document.querySelector('main a').href")
        assert back.split("#")[0] == fixture_report.resolve().as_uri()


JS_PIXELS = """(async () => {
  const img = new Image(); img.src = 'data:image/png;base64,%s'; await img.decode();
  const c = document.createElement('canvas'); c.width = img.width; c.height = img.height;
  const ctx = c.getContext('2d'); ctx.drawImage(img, 0, 0);
  const d = ctx.getImageData(0, 0, c.width, c.height).data;
  const colours = %s, tol = 40, counts = colours.map(() => 0);
  let dark = 0, sum = 0, sum2 = 0;
  for (let i = 0; i < d.length; i += 4) {
    const v = (d[i] + d[i + 1] + d[i + 2]) / 3; sum += v; sum2 += v * v;
    if (Math.max(d[i], d[i + 1], d[i + 2]) < 90) dark++;
    colours.forEach((rgb, k) => { if (Math.abs(d[i] - rgb[0]) <= tol && Math.abs(d[i + 1] - rgb[1]) <= tol
      && Math.abs(d[i + 2] - rgb[2]) <= tol) counts[k]++; });
  }
  const n = d.length / 4;
  return JSON.stringify({width: c.width, height: c.height, counts: counts, dark: dark,
                         std: Math.sqrt(Math.max(sum2 / n - (sum / n) ** 2, 0))});
})()"""


def screenshot_pixels(browser: Chromium, png: bytes, colours: list[str]) -> dict:
    """What a screenshot shows, decoded by the browser itself (an image drawn on a canvas):
    its size, the number of pixels near each of ``colours`` (#rrggbb, within 40 per channel),
    of dark pixels (text, axes) and the standard deviation of the brightness."""
    rgb = [[int(c[i : i + 2], 16) for i in (1, 3, 5)] for c in colours]
    res = browser.send(
        "Runtime.evaluate",
        {
            "expression": JS_PIXELS % (base64.b64encode(png).decode(), json.dumps(rgb)),
            "awaitPromise": True,
            "returnByValue": True,
        },
        timeout=60,
    )
    if "exceptionDetails" in res:
        raise CDPError(f"decoding the screenshot: {res['exceptionDetails']}")
    return json.loads(res["result"]["value"])


def test_fixture_report_screenshot(browser, fixture_report):
    """The summary chart as the screen shows it: its pixels hold the methods' colours (a blank
    or unstyled page, or a chart without markers, fails)."""
    load(browser, fixture_report)
    ARTIFACTS.mkdir(exist_ok=True)
    out = ARTIFACTS / "report-fixture-top.png"
    browser.screenshot(out, {"x": 0, "y": 0, "width": 1280, "height": 1600})
    top = screenshot_pixels(browser, out.read_bytes(), [])
    assert (top["width"], top["height"]) == (1280, 1600)
    assert top["std"] > 10 and top["dark"] > 5000  # not one flat colour: text and tables
    rect = json.loads(browser.evaluate("JSON.stringify(document.getElementById('forest').getBoundingClientRect())"))
    assert rect["width"] > 600 and rect["height"] > 300, rect
    chart = ARTIFACTS / "report-fixture-forest.png"
    browser.screenshot(
        chart,
        {
            "x": rect["x"],
            "y": rect["y"] + browser.evaluate("window.scrollY"),
            "width": rect["width"],
            "height": rect["height"],
        },
    )
    px = screenshot_pixels(browser, chart.read_bytes(), ["#c62828", "#1565c0"])
    # the markers and interval bars of CFF-SIR (red) and C-SIR (blue) in every one of the 9
    # cells: several pixels each; and the text and ticks
    assert px["counts"][0] > 9 * 20 and px["counts"][1] > 9 * 20, px
    assert px["dark"] > 2000, px


JS_FOREST = """JSON.stringify(Array.from(document.querySelectorAll('#forest circle.forest-mean')).map(c => {
  const r = c.getBoundingClientRect(), g = c.closest('g.forest-cell');
  return {manoeuvre: g.dataset.manoeuvre, case: g.dataset.case, variant: g.dataset.variant,
          method: c.dataset.method, mean: c.dataset.mean, low: c.dataset.low, high: c.dataset.high,
          ratio: c.dataset.ratio, x: r.x + r.width / 2, w: r.width, h: r.height};
}))"""


def test_summary_chart_is_drawn_with_the_numbers_of_statistics_csv(browser, repeats_pages):
    report, _ = repeats_pages
    console, network = load(browser, report)
    assert console == [] and network == []
    marks = json.loads(browser.evaluate(JS_FOREST))
    st = pd.read_csv(report.parent / "statistics.csv", keep_default_na=False, na_values=[""])
    st = st[(st.wheel == "mean") & (st.metric == "mae")]
    assert len(marks) == len(st) > 0
    assert all(m["w"] > 4 and m["h"] > 4 for m in marks)  # laid out, visible
    index = {(r.manoeuvre, r.case, r.variant, r.method): r for r in st.itertuples()}
    for m in marks:
        r = index[(m["manoeuvre"], m["case"], m["variant"], m["method"])]
        assert (float(m["mean"]), float(m["low"]), float(m["high"])) == (r.mean, r.ci_low, r.ci_high)
    # log axis: within a cell, the distance between two dots is proportional to the log of
    # their means' ratio (one scale per case)
    by_case: dict[str, list] = {}
    for m in marks:
        by_case.setdefault(m["case"], []).append(m)
    for case, ms in by_case.items():
        scales = []
        for a in ms:
            for b in ms:
                same = (a["manoeuvre"], a["variant"]) == (b["manoeuvre"], b["variant"])
                ratio = float(b["mean"]) / float(a["mean"])
                if same and abs(np.log10(ratio)) > 0.05:
                    scales.append((b["x"] - a["x"]) / np.log10(ratio))
        assert scales and max(scales) == pytest.approx(min(scales), rel=0.05), case
    # the ratio table: each method's mean over the cell's lowest mean
    cells = json.loads(
        browser.evaluate("""JSON.stringify(Array.from(
      document.querySelectorAll('#ratio-to-best td[data-ratio]')).map(td => td.dataset))""")
    )
    assert len(cells) == len(st)
    for c in cells:
        g = st[(st.manoeuvre == c["manoeuvre"]) & (st.case == c["case"]) & (st.variant == c["variant"])]
        best = g["mean"].min()
        assert float(c["ratio"]) == pytest.approx(
            index[(c["manoeuvre"], c["case"], c["variant"], c["method"])].mean / best, rel=1e-12
        )
    boards = json.loads(
        browser.evaluate("""JSON.stringify(Array.from(
      document.querySelectorAll('#leaderboard table')).map(t => t.dataset.case))""")
    )
    assert boards == ["clean", "noise"]


def test_csp_blocks_any_network_access(browser, fixture_report):
    load(browser, fixture_report)
    res = browser.send(
        "Runtime.evaluate",
        {
            "expression": "fetch('http://127.0.0.1:9/probe').then(() => 'fetched', () => 'blocked')",
            "awaitPromise": True,
            "returnByValue": True,
        },
    )
    assert res["result"]["value"] == "blocked"
    time.sleep(0.3)
    events = browser.drain()
    sent = [
        e
        for e in events
        if e.get("method") == "Network.requestWillBeSent" and "127.0.0.1:9" in e["params"]["request"]["url"]
    ]
    csp = [
        e
        for e in events
        if e.get("method") in ("Log.entryAdded", "Runtime.consoleAPICalled")
        and "Content Security Policy" in json.dumps(e)
    ]
    assert sent == [], "the page's CSP let a request out"
    assert csp, "no Content-Security-Policy violation reported"


# --- the report of a real quick run (fxbench run --quick) ------------------------------------


@pytest.fixture(scope="module")
def quick_report(quick_run) -> Path:
    """The index.html of the session's ``fxbench run --quick`` (tests/conftest.py)."""
    proc, lines, reports = quick_run.proc, quick_run.lines, quick_run.reports_dir
    assert proc.returncode in (0, 1), proc.stdout[-3000:] + proc.stderr[-3000:]
    assert lines, proc.stderr[-3000:]
    index = Path(lines[-1])
    assert index.name == "index.html" and index.is_file(), lines[-3:]
    assert index.parent.parent == reports
    return index


@pytest.mark.slow
def test_quick_run_report_in_chromium(browser, quick_report):
    console, network = load(browser, quick_report)
    assert console == [], console
    assert network == [], network
    run = quick_report.parent
    st = pd.read_csv(run / "statistics.csv", keep_default_na=False, na_values=[""])
    statuses = [json.loads(p.read_text()) for p in sorted(run.glob("cells/*/status.json"))]
    validation = sorted({(s["manoeuvre"], s.get("variant", "nominal")) for s in statuses if s["kind"] == "validation"})
    assert validation, "the quick run has no validation manoeuvre"
    several = len({v for _, v in validation}) > 1
    for man, variant in validation:
        table = f"summary-{man}-{variant}" if several else f"summary-{man}"
        rows = json.loads(browser.evaluate(JS_TABLE % table))
        assert rows, f"no summary table {table}"
        cells = {}  # (case label, method label) -> row, following the rowspan
        case = None
        for r in rows[2:]:
            if r and r[0] in ("without noise or interference", "with noise", "with interference"):
                case, r = r[0], r[1:]
            cells[(case, r[0])] = r
        for s in statuses:
            if (s["manoeuvre"], s.get("variant", "nominal")) != (man, variant) or s["state"] != "done":
                continue
            label = {
                "clean": "without noise or interference",
                "noise": "with noise",
                "interference": "with interference",
            }[s["case"]]
            for method, name in (("cffsir", "CFF-SIR"), ("csir", "C-SIR")):
                row = st[
                    (st.manoeuvre == man)
                    & (st.case == s["case"])
                    & (st.variant == variant)
                    & (st.method == method)
                    & (st.wheel == "mean")
                    & (st.metric == "mae")
                ]
                row = row.iloc[0]
                want = fmt_value(float(row["mean"]))
                if row.n > 1 and not np.isnan(row.ci_low):
                    want += f" [{fmt_value(row.ci_low)}, {fmt_value(row.ci_high)}]"
                assert (label, name) in cells, (man, label, name)
                assert cells[(label, name)][1] == want
    plots = [p for p in json.loads(browser.evaluate(JS_PLOTS)) if p["visible"]]
    assert plots and all(p["drawn"] == p["paths"] > 0 for p in plots)
    ARTIFACTS.mkdir(exist_ok=True)
    top = ARTIFACTS / "report-quick-top.png"
    browser.screenshot(top, {"x": 0, "y": 0, "width": 1280, "height": 1500})
    rect = json.loads(browser.evaluate("JSON.stringify(document.getElementById('traces').getBoundingClientRect())"))
    traces = ARTIFACTS / "report-quick-traces.png"
    browser.screenshot(
        traces, {"x": 0, "y": rect["y"] + browser.evaluate("window.scrollY"), "width": 1280, "height": 1300}
    )
    for png in (top, traces):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000


@pytest.mark.slow
def test_quick_run_report_rebuilds_identically(quick_report, tmp_path):
    run = quick_report.parent
    copy = tmp_path / run.name
    shutil.copytree(run, copy)
    proc = subprocess.run(
        [sys.executable, "-m", "testbench.cli", "report", str(copy)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode in (0, 1), proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == str(copy / "index.html")
    assert (copy / "index.html").read_bytes() == quick_report.read_bytes()


# --- a run with repeats, and its comparison with a baseline -----------------------------------


@pytest.fixture(scope="module")
def repeats_pages(tmp_path_factory) -> tuple[Path, Path]:
    """(report, comparison page) of synthetic runs with 3 repeats: the run degrades CFF-SIR on
    the J-turn with noise and improves C-SIR on the clean J-turn (test data)."""
    root = tmp_path_factory.mktemp("browser-repeats")
    common = dict(repeats=3, validation=("jturn", "dyno_validation"), cases=("clean", "noise"), n=800)
    base = write_run(root / "b", FixtureSpec(**common))
    run = write_run(
        root / "r",
        FixtureSpec(
            **common, cell_errors={("jturn", "noise"): {"cffsir": (2.5, 2.0)}, ("jturn", "clean"): {"csir": (1.0, 4.0)}}
        ),
    )
    report = finish_run(run).index_html
    return report, finish_comparison(base, run).index_html


def test_repeats_report_cells_equal_statistics_csv(browser, repeats_pages):
    report, _ = repeats_pages
    console, network = load(browser, report)
    assert console == [] and network == []
    rows = json.loads(browser.evaluate(JS_TABLE % "summary-jturn"))
    st = pd.read_csv(report.parent / "statistics.csv")
    row = st[
        (st.manoeuvre == "jturn")
        & (st.case == "clean")
        & (st.method == "cffsir")
        & (st.wheel == "mean")
        & (st.metric == "mae")
    ].iloc[0]
    assert rows[2][:3] == [
        "without noise or interference",
        "CFF-SIR",
        f"{fmt_value(row['mean'])} [{fmt_value(row.ci_low)}, {fmt_value(row.ci_high)}]",
    ]
    ARTIFACTS.mkdir(exist_ok=True)
    browser.screenshot(ARTIFACTS / "report-repeats-top.png", {"x": 0, "y": 0, "width": 1280, "height": 1600})


def test_comparison_page_in_chromium(browser, repeats_pages):
    _, page = repeats_pages
    console, network = load(browser, page)
    assert console == [] and network == []
    assert browser.evaluate("document.title").startswith("fxbench baseline comparison")
    csv = pd.read_csv(page.parent / "compare.csv")
    for verdict, table, ascending in (("worse", "regressions-table", False), ("better", "improvements-table", True)):
        rows = json.loads(browser.evaluate(JS_TABLE % table))[1:]
        want = csv[csv.verdict == verdict].sort_values("change", ascending=ascending)
        assert len(rows) == len(want) > 0
        for r, (_, w) in zip(rows, want.iterrows()):
            assert r[0] == verdict and (r[2], r[3], r[5]) == (w.manoeuvre, w.case, w.metric)
            assert (r[6], r[7]) == (fmt_value(w.baseline), fmt_value(w.run))
            assert r[9] == f"{100 * w.change:+.2f} %"
            assert r[10] == f"[{100 * w.ci_low:+.2f} %, {100 * w.ci_high:+.2f} %]"
    assert set(json.loads(browser.evaluate(JS_TABLE % "regressions-table"))[1][1:2]) == {"CFF-SIR"}
    # the overlays are on demand: hidden until their <details> is opened
    shown = "Array.from(document.querySelectorAll('svg.plot')).filter(s => s.checkVisibility()).length"
    assert browser.evaluate("document.querySelectorAll('svg.plot').length") == 8
    assert browser.evaluate(shown) == 0
    browser.evaluate("document.querySelectorAll('details.traces').forEach(d => d.open = true)")
    assert browser.evaluate(shown) == 8
    plots = json.loads(browser.evaluate(JS_PLOTS))
    assert all(p["visible"] and p["drawn"] == p["paths"] > 0 for p in plots)
    ARTIFACTS.mkdir(exist_ok=True)
    out = ARTIFACTS / "compare-fixture.png"
    browser.screenshot(out, {"x": 0, "y": 0, "width": 1280, "height": 1800})
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000
