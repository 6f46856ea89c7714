"""The HTML pages of `cosim report` in a real browser: Debian's chromium, headless, driven by
playwright. Real folders (a run, a sweep with a failing run, a comparison) are made by the real
commands; each page is opened from its file with every other request aborted and counted (a
self-contained page makes none), and must draw every figure it says it has, without a console or
page error, with its key texts visible. A full-page screenshot of each is kept in
build/test-artifacts/html/<kind>.png."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import textwrap
import time
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import cosim
import cosim.runner
from cosim.html_report import write_page
from cosim.plots import envelope

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "scenarios"
ARTIFACTS = ROOT / "build" / "test-artifacts" / "html"
CHROMIUM = Path("/usr/bin/chromium")
# we run as root (no sandbox) on a machine without network: without these chromium reaches for Google's hosts
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]

REFUSING_BLOCK = '''
from cosim.blocks import PythonBlock, output, parameter


class RefusesNegative(PythonBlock):
    """Fails its run (a Python exception) at t = 0.2 s when its parameter is negative."""

    VARIABLES = [parameter("value", 0.0, "1"), output("y", "1")]

    def compute(self, time):
        if self.values[self.i_value] < 0 and time >= 0.2:
            raise RuntimeError("RefusesNegative refuses a negative value")
        self.values[self.i_y] = self.values[self.i_value]
'''


def cosim_command(*args: str, env=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True, text=True, timeout=300,
                          cwd=ROOT, env=env)


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    """name -> a real folder: a short run of the default scenario (the blade touches the insulation at
    0.5 s), a serial sweep with one failing run, a comparison of two controllers on two cables."""
    base = tmp_path_factory.mktemp("html")
    proc = cosim_command("run", str(SCENARIOS / "default.toml"), "--set", "simulation.stop=0.7", "--plot", "-o",
                         str(base / "run"))
    assert proc.returncode == 0, proc.stderr
    (base / "refusing_block.py").write_text(REFUSING_BLOCK)
    scenario = base / "refusing.toml"
    scenario.write_text((SCENARIOS / "default.toml").read_text()
                        + '\n[components.checker]\nblock = "refusing_block:RefusesNegative"\n'
                        # the blade rotates later: a stripping operation, whose success rate is drawn
                        + '\n[[events]]\ntime = 0.6\nset = "cable.rotation_speed"\nvalue = 5.0\n')
    spec = {"title": "three cables, the last one refused", "scenario": str(scenario), "design": {"kind": "list"},
            "parameters": {"checker.value": {"values": [0.0, 0.0, -1.0]},
                           "cable.insulation_thickness": {"values": [3.0e-3, 3.2e-3, 3.1e-3]}},
            "overrides": {"simulation.stop": 0.7}}
    with pytest.MonkeyPatch.context() as patch:
        patch.syspath_prepend(str(base))  # the block's module, for the serial executor's forked runs
        cosim.sweep(cosim.load_spec(spec), "serial", folder=base / "sweep", progress=False)
    proc = cosim_command("run", str(scenario), "--set", "checker.value=-1", "-o", str(base / "failed_run"),
                         env={**os.environ, "PYTHONPATH": str(base)})
    assert proc.returncode == 1, proc.stderr
    scenario = cosim.runner.structure_of(SCENARIOS / "constant_force_stiffness_jump.toml", {"simulation.stop": 1.0})
    cosim.compare(scenario, n=2, controllers=["rls_impedance", "general_impedance"], executor="serial",
                  folder=base / "comparison", progress=False)
    return {"run": base / "run", "failed_run": base / "failed_run", "sweep": base / "sweep",
            "comparison": base / "comparison", "base": base}


@pytest.fixture(scope="module")
def browser():
    if not CHROMIUM.is_file():
        pytest.fail(f"no chromium at {CHROMIUM}: the HTML reports are tested in a real browser; install Debian's "
                    "chromium (apt-get install chromium; .ci/run does)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS, headless=True)
        try:
            yield browser
        finally:
            browser.close()


# what each drawn figure shows, read from the browser's DOM: the plotly svg, the traces of its data and
# those drawn (a line with a path, or markers)
FIGURES_SCRIPT = """() => Array.from(document.querySelectorAll('.js-plotly-plot')).map(plot => {
    const svg = plot.querySelector('svg.main-svg');
    const box = svg ? svg.getBoundingClientRect() : {width: 0, height: 0};
    const drawn = Array.from(plot.querySelectorAll('.scatterlayer .trace')).filter(trace =>
        Array.from(trace.querySelectorAll('path.js-line, path.js-fill')).some(p => (p.getAttribute('d') || '').length > 4)
        || trace.querySelectorAll('path.point').length > 0).length;
    return {id: plot.id, width: box.width, height: box.height, traces: (plot.data || []).length, drawn: drawn,
            points: (plot._fullData || []).map(trace => trace._length)};  // the samples plotly drew of each
})"""


@contextlib.contextmanager
def opened(browser, path: Path, kind: str):
    """The page of `path` loaded in a fresh browser context, every request but its own file aborted;
    yields (page, problems) and keeps a full-page screenshot as ARTIFACTS/<kind>.png."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    context = browser.new_context(viewport={"width": 1300, "height": 900})
    try:
        page = context.new_page()
        url = path.resolve().as_uri()
        problems = {"console": [], "pageerror": [], "requests": []}
        page.on("console", lambda message: problems["console"].append(message.text) if message.type == "error" else None)
        page.on("pageerror", lambda error: problems["pageerror"].append(str(error)))

        def route(request_route):
            if request_route.request.url == url:
                request_route.continue_()
            else:  # a self-contained page asks for nothing else
                problems["requests"].append(request_route.request.url)
                request_route.abort()

        page.route("**/*", route)
        page.goto(url, wait_until="load")
        try:
            page.wait_for_function("document.querySelectorAll('.js-plotly-plot .main-svg').length >= "
                                   "+document.body.dataset.figures", timeout=15_000)
        except PlaywrightTimeout:
            pytest.fail(f"{path} did not draw its figures within 15 s: {problems}")
        yield page, problems
        assert problems == {"console": [], "pageerror": [], "requests": []}  # also after the test's clicks
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(ARTIFACTS / f"{kind}.png"), full_page=True)
    finally:
        context.close()


def check_drawn(page, problems, figures: int) -> list[dict]:
    """The page made no request, logged no error, says it has `figures` figures and drew each one."""
    assert problems == {"console": [], "pageerror": [], "requests": []}
    assert int(page.get_attribute("body", "data-figures")) == figures
    drawn = page.evaluate(FIGURES_SCRIPT)
    assert len(drawn) == figures
    for figure in drawn:
        assert figure["width"] > 100 and figure["height"] > 100, figure
        assert figure["traces"] >= 1 and figure["drawn"] >= 1, figure
    return drawn


def report(folder: Path, *args: str) -> Path:
    proc = cosim_command("report", str(folder), *args)
    assert proc.returncode == 0, proc.stderr
    path = folder / "report.html"
    assert f"wrote {path}" in proc.stdout
    return path


def test_the_run_page_in_a_browser(folders, browser):
    run = folders["run"]
    path = report(run)
    meta = json.loads((run / "metadata.json").read_text())
    with opened(browser, path, "run") as (page, problems):
        # a figure per PNG that `cosim run --plot` drew from the same charts
        drawn = check_drawn(page, problems, len(list(run.glob("*.png"))))
        assert all(figure["drawn"] == figure["traces"] for figure in drawn)  # every trace of every figure
        assert page.locator("#status").inner_text() == "ok" and page.locator("#status").is_visible()
        metrics = page.locator("#metrics")
        assert metrics.is_visible() and metrics.locator("tbody tr").count() == len(meta["metrics"])
        assert "peak_force_N" in metrics.inner_text()
        scenario = page.locator("pre.scenario")
        assert scenario.is_visible() and "Position-controlled feed into the insulation" in scenario.inner_text()
        provenance = page.locator("#provenance").inner_text()
        assert meta["scenario_hash"] in provenance and meta["kernel"] in provenance
        assert meta["fmus"]["cable"]["sha256"] in page.inner_text("body")
        assert page.locator(".reduced").count() == 0  # 701 samples reach the browser whole


def test_the_page_of_a_failed_run_shows_its_error_and_the_rows_before(folders, browser):
    failed = folders["failed_run"]
    path = report(failed)
    meta = json.loads((failed / "metadata.json").read_text())
    assert meta["status"] == "failed"
    with opened(browser, path, "failed_run") as (page, problems):
        check_drawn(page, problems, 4)  # force, position, voltage, current up to the failure
        assert page.locator("#status").inner_text() == "failed"
        error = page.locator("pre.error")
        assert error.is_visible() and "RefusesNegative refuses a negative value" in error.inner_text()
        assert meta["error"].splitlines()[0] in error.inner_text()


def test_the_page_of_a_generic_scenario_draws_each_components_signals(test_fmus, tmp_path, browser):
    """Any other scenario (two test FMUs, the generic analysis): a figure per component, an axis per unit."""
    proc = cosim_command("run", str(ROOT / "tests" / "models" / "oscillator.toml"), "--plot", "-o", str(tmp_path / "osc"))
    assert proc.returncode == 0, proc.stderr
    path = report(tmp_path / "osc")
    frame = cosim.results.read_frame(tmp_path / "osc")
    components = {column.split(".")[0] for column in frame.columns}
    units = {component: {frame.attrs["units"][c] for c in frame.columns if c.startswith(component + ".")}
             for component in components}
    with opened(browser, path, "generic_run") as (page, problems):
        drawn = check_drawn(page, problems, len(components))
        # the axes of each component's figure: one per unit of its signals
        axes = page.evaluate("() => Array.from(document.querySelectorAll('.js-plotly-plot')).map(plot => "
                             "plot.querySelectorAll('.cartesianlayer > g.subplot').length)")
        assert sorted(axes) == sorted(len(u) for u in units.values())
        assert sum(figure["traces"] for figure in drawn) == len(frame.columns)
        assert page.locator("#status").inner_text() == "ok" and page.locator("#metrics tbody tr").count() > 0


def test_a_long_trace_reaches_the_browser_as_its_envelope(folders, browser, tmp_path):
    """With at most 100 points a trace, every trace of 701 samples is reduced, said under its figure."""
    path = write_page(folders["run"], tmp_path / "reduced.html", max_points=100)
    with opened(browser, path, "run_reduced") as (page, problems):
        drawn = check_drawn(page, problems, len(list(folders["run"].glob("*.png"))))
        assert max(n for figure in drawn for n in figure["points"]) <= 100
        notes = page.locator(".reduced")
        assert notes.count() == sum(figure["traces"] for figure in drawn) and notes.first.is_visible()
        assert "701 samples shown as" in notes.first.inner_text()


def test_the_envelope_keeps_every_peak():
    rng = np.random.default_rng(3)
    y = rng.normal(size=100_001) * 0.01
    spikes = rng.choice(len(y), 20, replace=False)
    y[spikes] = np.where(np.arange(20) % 2, 5.0, -5.0)
    y[500:900] = np.nan  # a gap stays a gap
    kept = envelope(y, 2_000)
    assert 1_990 <= len(kept) <= 2_000 and np.all(np.diff(kept) > 0)  # the budget used, not exceeded
    assert set(spikes) <= set(kept)
    assert np.isnan(y[kept]).any() and np.nanmax(y[kept]) == np.nanmax(y) and np.nanmin(y[kept]) == np.nanmin(y)
    assert list(envelope(y[:50], 2_000)) == list(range(50))  # short traces are left whole


def test_the_sweep_page_in_a_browser(folders, browser):
    sweep = folders["sweep"]
    scenario_file = Path(cosim.read(sweep).manifest["scenario_file"])
    scenario_file.write_text(scenario_file.read_text() + "\n# edited after the sweep\n")  # the page shows what ran
    path = report(sweep, "-q")
    # the PNGs and report.md of the sweep report stay
    assert (sweep / "report" / "report.md").is_file() and len(list((sweep / "report").glob("*.png"))) > 10
    result = cosim.read(sweep)
    summary = result.summary
    assert list(summary.status) == ["ok", "ok", "failed"]
    # a figure per metric that some run has a number of, against each swept parameter
    numeric = [m for m in result.metrics if np.isfinite(summary[m].astype(float)).any()]
    assert "success" in numeric  # the outcome: its rate with the Wilson band
    with opened(browser, path, "sweep") as (page, problems):
        check_drawn(page, problems, len(numeric) * len(result.parameters))
        assert page.locator("#status").inner_text() == "failed"
        table = page.locator("#summary")
        assert table.is_visible() and table.locator("tbody tr").count() == len(summary)
        failed = page.locator(".failed-run")
        assert failed.count() == 1 and summary.run_id.iloc[2] in failed.inner_text()
        error = page.locator("pre.error")
        assert error.is_visible() and "RefusesNegative refuses a negative value" in error.inner_text()
        scenario = page.locator("pre.scenario").inner_text()
        assert "refusing_block:RefusesNegative" in scenario and "edited after the sweep" not in scenario
        # sortable: a click on the head of checker.value puts the failed run (-1) first
        table.locator("th", has_text="checker.value").click()
        assert table.locator("tbody tr").first.locator("td").first.inner_text() == summary.run_id.iloc[2]


def test_the_comparison_page_in_a_browser(folders, browser):
    comparison = folders["comparison"]
    path = report(comparison)
    table = pd.read_csv(comparison / "table.csv")
    with opened(browser, path, "comparison") as (page, problems):
        # a figure per PNG that cosim compare drew from the same charts
        check_drawn(page, problems, len(list(comparison.glob("*.png"))))
        table2 = page.locator("#table2")
        assert table2.is_visible() and table2.locator("tbody tr").count() == len(table)
        for controller in table.controller:
            assert controller in table2.inner_text()
            assert controller in page.locator("#nominal-metrics thead").inner_text()
        assert "force_rmse_N" in page.locator("#nominal-metrics").inner_text()
        assert page.locator("#status").inner_text() == "ok" and "Failed trial runs (0)" in page.inner_text("body")
        assert "Constant force tracking" in page.locator("pre.scenario").inner_text()


class References(HTMLParser):
    """The addresses a browser would load from a page: script src, link href, img/iframe/source src."""

    def __init__(self):
        super().__init__()
        self.addresses: list[str] = []

    def handle_starttag(self, tag, attrs):
        for name, value in attrs:
            if (name == "src" and tag in ("script", "img", "iframe", "source", "embed", "video", "audio")) or \
                    (name == "href" and tag == "link"):
                self.addresses.append(value or "")


def test_a_page_refers_to_nothing_outside_itself(folders):
    for kind in ("run", "sweep", "comparison"):
        page = write_page(folders[kind], folders["base"] / f"{kind}.html")
        content = page.read_text()
        parser = References()
        parser.feed(content)
        # no address at all: not even a relative one (plotly.js or MathJax beside the page)
        assert parser.addresses == [], kind
        style = content[content.index("<style>"):content.index("</style>")]
        assert "url(" not in style and "@import" not in style and "@font-face" not in style
        assert content.count("* plotly.js v") == 1  # embedded once, not once per figure


def test_report_of_a_folder_that_is_none_says_what_it_expected(tmp_path):
    proc = cosim_command("report", str(tmp_path))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert f"{tmp_path} is not a folder cosim can report on" in proc.stderr
    for expected in ("metadata.json", "sweep.json", "trials/ and nominal/"):
        assert expected in proc.stderr
    proc = cosim_command("report", str(tmp_path / "missing"))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert f"no such folder: {tmp_path / 'missing'}" in proc.stderr
    assert not list(tmp_path.iterdir())  # nothing written


def test_text_from_the_folder_is_shown_as_text_never_run(folders, browser, tmp_path):
    """A title, a metric's name, an error and the scenario text with markup in them (a scenario is anyone's
    file): shown literally, no script of theirs runs."""
    import shutil

    folder = tmp_path / "hostile"
    shutil.copytree(folders["run"], folder, ignore=shutil.ignore_patterns("report.html"))
    attack = '</script><script>window.hacked = 1</script><img src=x onerror="window.hacked = 2">&amp;'
    meta = json.loads((folder / "metadata.json").read_text())
    meta.update(title=f"feed {attack}", status="failed", error=f"boom {attack}",
                scenario_text=meta["scenario_text"] + f"\n# {attack}\n",
                metrics={**meta["metrics"], f"peak{attack}_N": 1.0})
    (folder / "metadata.json").write_text(json.dumps(meta))
    path = report(folder)
    with opened(browser, path, "hostile") as (page, problems):
        assert page.evaluate("window.hacked") is None and page.locator("img").count() == 0
        assert attack in page.locator("h1").inner_text()
        assert attack in page.locator("pre.error").inner_text() and attack in page.locator("pre.scenario").inner_text()
        assert f"peak{attack}_N" in page.locator("body").inner_text()
        assert problems == {"console": [], "pageerror": [], "requests": []}


@pytest.mark.parametrize("damage, expected", [
    ("cut", "result.parquet: cannot be read as parquet"),
    ("status", "metadata.json: 'status' is of type int, expected a string"),
    ("analysis", "metadata.json: 'analysis' is of type str, expected a JSON object"),
    ("list", "metadata.json: expected a JSON object, got a list"),
    ("not json", "metadata.json: not a JSON file as cosim writes it"),
])
def test_a_damaged_run_folder_is_named_with_its_file(folders, tmp_path, damage, expected):
    """A run folder cut short or edited by hand: exit 2 and the file, no traceback, nothing written."""
    import shutil

    folder = tmp_path / "run"
    shutil.copytree(folders["run"], folder, ignore=shutil.ignore_patterns("report.html"))
    meta = json.loads((folder / "metadata.json").read_text())
    if damage == "cut":
        (folder / "result.parquet").write_bytes((folder / "result.parquet").read_bytes()[:500])
    elif damage == "not json":
        (folder / "metadata.json").write_text('{"status": "ok", ')
    else:
        edited = [] if damage == "list" else {**meta, damage: 3 if damage == "status" else "wire_stripper"}
        (folder / "metadata.json").write_text(json.dumps(edited))
    proc = cosim_command("report", str(folder))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert expected in proc.stderr
    assert not (folder / "report.html").exists()


@pytest.mark.parametrize("edit, expected", [
    (lambda manifest: {**manifest, "parameters": "checker.value"}, "'parameters' is of type str, expected a list"),
    (lambda manifest: [manifest], "expected a JSON object, got a list"),
    (lambda manifest: {}, "no 'parameters' entry"),
])
def test_a_damaged_sweep_folder_is_named_with_its_file(folders, tmp_path, edit, expected):
    import shutil

    folder = tmp_path / "sweep"
    shutil.copytree(folders["sweep"], folder, ignore=shutil.ignore_patterns("report.html", "report"))
    manifest = folder / "sweep.json"
    manifest.write_text(json.dumps(edit(json.loads(manifest.read_text()))))
    spec = tmp_path / "spec.toml"  # the sweep again, resumed into the damaged folder
    spec.write_text(textwrap.dedent(f"""\
        scenario = "{folders['base'] / 'refusing.toml'}"
        [design]
        kind = "list"
        [parameters]
        "checker.value" = {{ values = [0.0, 0.0, -1.0] }}
        "cable.insulation_thickness" = {{ values = [3.0e-3, 3.2e-3, 3.1e-3] }}
        [overrides]
        "simulation.stop" = 0.7
        """))
    for command in (["report", str(folder)], ["sweep", str(spec), "-o", str(folder), "--resume", "--executor", "serial"]):
        proc = cosim_command(*command, env={**os.environ, "PYTHONPATH": str(folders["base"])})
        assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
        assert f"{manifest}: {expected}" in proc.stderr
    assert not (folder / "report.html").exists()


def test_open_hands_the_written_page_to_the_web_browser(folders, tmp_path):
    """--open goes through Python's webbrowser, which runs $BROWSER: here a script that notes its URL."""
    opened_file = tmp_path / "opened.txt"
    fake = tmp_path / "fake-browser"
    fake.write_text(textwrap.dedent(f"""\
        #!/bin/sh
        echo "$1" > {opened_file}
        """))
    fake.chmod(0o755)
    out = tmp_path / "page.html"
    proc = cosim_command("report", str(folders["run"]), "-o", str(out), "--open",
                         env={**os.environ, "BROWSER": str(fake)})
    assert proc.returncode == 0, proc.stderr
    assert f"wrote {out}" in proc.stdout and out.is_file()
    deadline = time.monotonic() + 10
    while not opened_file.is_file() and time.monotonic() < deadline:  # the browser is started, not waited for
        time.sleep(0.05)
    assert opened_file.read_text().strip() == out.resolve().as_uri()
