"""``report.html`` opened in a real browser (Debian's chromium, driven by Playwright): offline, no
console error, the expected traces, a slider and a play button that move the markers to the
recorded positions, a non-blank picture; for the paper's 3 quads and a generated 48-quad grid."""

import io
import re
import os
import shutil

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from quadfmi.cli import main as cli_main
from quadfmi.formation.summary import MANY_QUADS
from quadfmi.output import MANIFEST
from quadfmi.run import run_formation

CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
DIVS = ("paths", "distances", "activations", "error")


@pytest.fixture(scope="module")
def browser():
    """Debian's chromium through Playwright (skipped without it on a developer's machine; a
    failure under CI, whose .ci/run installs it)."""
    executable = shutil.which("chromium")
    if executable is None:
        if os.environ.get("CI"):
            raise RuntimeError("CI: the report tests need Debian's chromium (.ci/run installs it)")
        pytest.skip("no chromium")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=executable, args=CHROMIUM_ARGS)
        yield browser
        browser.close()


@pytest.fixture(scope="module")
def three(artefacts, tmp_path_factory):
    """Example 2 for 6 s: follower 2's supervisor acts once."""
    out = tmp_path_factory.mktemp("report") / "example2"
    run_formation(artefacts["arrowhead.ssp"], parameter_set="example2", stop_time=6.0, out_dir=out, figures=False)
    return out


@pytest.fixture(scope="module")
def forty_eight(artefacts, tmp_path_factory):
    """A generated 48-quad grid (quadfmi formation), 0.5 s."""
    root = tmp_path_factory.mktemp("report48")
    assert cli_main(["formation", "--quads", "48", "--out", str(root / "grid48")]) == 0
    run_formation(root / "grid48", stop_time=0.5, out_dir=root / "out", figures=False)
    return root / "out"


def open_report(browser, folder):
    """The report loaded with every request recorded and every console error kept."""
    page = browser.new_page(viewport={"width": 1200, "height": 900})
    # Playwright's 30 s default ran out at load 6 (two test workers and four busy processes on two
    # cores) while plotly drew the page; a wait, not a bound on the report's speed (a benchmark's)
    page.set_default_timeout(120_000)
    seen = {"errors": [], "requests": []}
    page.on("console", lambda m: seen["errors"].append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: seen["errors"].append(str(e)))
    page.on("request", lambda r: seen["requests"].append(r.url))
    url = (folder / "report.html").resolve().as_uri()
    page.goto(url)
    page.wait_for_function(f"document.querySelectorAll('.js-plotly-plot').length == {len(DIVS)}")
    return page, seen, url


def markers(page):
    """The marker trace's positions as plotly drew them (its full data: the page holds them as
    base64 typed arrays, which plotly decodes there), and the slider's position."""
    return page.evaluate("""() => { const gd = document.getElementById('paths'), m = gd._fullData[gd._fullData.length - 1];
        return {x: Array.from(m.x), y: Array.from(m.y), z: Array.from(m.z), active: gd.layout.sliders[0].active,
                time: Number(gd.layout.sliders[0].steps[gd.layout.sliders[0].active].args[0][0])}; }""")


def recorded_positions(folder, time, quads):
    rows = pd.read_csv(folder / "results.csv")
    row = rows.iloc[int(np.argmin(np.abs(rows["time"] - time)))]
    return np.array([[row[f"{q}_plant.{a}"] for q in quads] for a in "xyz"])


def expected_traces(summary, quads):
    acted = sum(1 for s in summary["supervisors"] if s["activations"])
    small = len(quads) <= MANY_QUADS
    return {"paths": len(quads) + acted + 1 if small else 1 + bool(acted) + 1,     # paths, evading, markers
            "distances": len(quads) * (len(quads) - 1) // 2 if small else 2,
            "activations": 1 if acted else 0,
            "error": len(quads) - 1 if small else 2}


@pytest.mark.parametrize("case", ["three", "forty_eight"])
def test_report_in_chromium(browser, request, case):
    import json

    folder = request.getfixturevalue(case)
    summary = json.loads((folder / "summary.json").read_text())
    quads = [q for q in pd.read_csv(folder / "results.csv", nrows=0).columns
             if q.endswith("_plant.x")]
    quads = [q[: -len("_plant.x")] for q in quads]
    assert len(quads) == {"three": 3, "forty_eight": 48}[case] and summary["report"] == "report.html"
    page, seen, url = open_report(browser, folder)
    try:
        counts = page.evaluate(f"{list(DIVS)}.map(id => document.getElementById(id).data.length)")
        assert dict(zip(DIVS, counts)) == expected_traces(summary, quads)
        # the markers start on the first recorded row
        start = markers(page)
        assert start["active"] == 0
        assert np.array([start["x"], start["y"], start["z"]]) == pytest.approx(
            recorded_positions(folder, start["time"], quads), abs=1e-4)
        # a click on the slider's rail moves every marker to the recorded positions at its time
        rail = page.locator("#paths .slider-rail-rect").bounding_box()
        page.mouse.click(rail["x"] + 0.6 * rail["width"], rail["y"] + rail["height"] / 2)
        page.wait_for_function("document.getElementById('paths').layout.sliders[0].active > 0")
        page.wait_for_timeout(200)
        moved = markers(page)
        assert moved["time"] == pytest.approx(0.6 * summary["stop_time"], abs=0.03 * summary["stop_time"])
        assert np.array([moved["x"], moved["y"], moved["z"]]) == pytest.approx(
            recorded_positions(folder, moved["time"], quads), abs=1e-4)
        assert not np.allclose(moved["x"] + moved["y"], start["x"] + start["y"], atol=1e-3)
        # the play button moves them on from there: once plotly holds the slider's frame as its
        # current one (play starts from it; on a loaded machine the rail's frame can be drawn
        # before it is, and play then started from the first frame, 80 ms a frame)
        page.wait_for_function("""() => { const gd = document.getElementById('paths'), s = gd.layout.sliders[0];
            return gd._fullLayout._currentFrame === s.steps[s.active].args[0][0]; }""")
        page.click("#paths-play")
        page.wait_for_function(f"document.getElementById('paths').layout.sliders[0].active > {moved['active']}")
        page.click("#paths-pause")
        picture = np.asarray(Image.open(io.BytesIO(page.locator("#paths").screenshot())).convert("RGB"))
        assert (picture.min(axis=2) < 200).mean() > 0.01                       # not blank
        assert len(np.unique(picture.reshape(-1, 3), axis=0)) > 50             # the quads' colours
        assert seen["errors"] == []
        assert set(seen["requests"]) == {url}                                 # nothing fetched
    finally:
        page.close()


def test_no_report_writes_none(artefacts, tmp_path, capsys):
    out = tmp_path / "out"
    assert cli_main(["run", str(artefacts["arrowhead.ssp"]), "--stop-time", "0.05", "--no-figures",
                     "--no-report", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "results.csv", "summary.json"]


def test_run_animate_writes_the_video_beside_the_figures(artefacts, tmp_path):
    out = tmp_path / "out"
    summary = run_formation(artefacts["arrowhead.ssp"], parameter_set="example2", stop_time=0.5, out_dir=out,
                            animate=True)
    assert summary["animation"] == "flight.mp4" and (out / "flight.mp4").stat().st_size > 0
    assert {"top_view.png", "distances.png", "report.html", "flight.mp4"} <= {p.name for p in out.iterdir()}


def test_without_positions_neither_report_nor_animation(artefacts, tmp_path):
    out = tmp_path / "out"
    summary = run_formation(artefacts["arrowhead.ssp"], stop_time=0.05, out_dir=out, outputs=["*_plant.x"],
                            figures=False, animate=True)
    assert summary["report"] is None and summary["animation"] is None
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "results.csv", "summary.json"]


def test_the_summary_shows_numbers_rounded_to_what_they_mean_and_names_every_column():
    from quadfmi.views.report import summary_html

    summary = {"ssp": "arrowhead.ssp", "parameter_set": "example1", "stop_time": 20.0, "step": 0.001,
               "output_interval": 0.01, "wall_time": 0.20804337500004522, "real_time_factor": 96.13455791,
               "pairs": [{"a": "follower1", "b": "follower2", "min_distance": 0.0394, "t_min": 4.771, "collision": True},
                         {"a": "leader", "b": "follower1", "min_distance": 4.5, "t_min": 0.0, "collision": False}]}
    page = summary_html(summary, 3)
    cells = lambda row: re.findall(r"<t[dh]>(.*?)</t[dh]>", row)  # noqa: E731
    rows = {cells(r)[0]: cells(r)[1:] for r in re.findall(r"<tr>(.*?)</tr>", page)}
    assert rows["wall_time"] == ["0.208 s"] and rows["real_time_factor"] == ["96.1"]
    assert rows["stop_time"] == ["20 s"] and rows["step"] == ["0.001 s"] and rows["output_interval"] == ["0.01 s"]
    assert rows["a"] == ["b", "min distance [m]", "at t [s]", "collision (&lt; 0.1 m)"]     # the header
    assert rows["follower1"] == ["follower2", "0.039", "4.771", "yes"]
    assert rows["leader"] == ["follower1", "4.500", "0.000", "no"]


@pytest.fixture(scope="module")
def comparison(artefacts, tmp_path_factory):
    """``quadfmi compare A B --out DIR`` of Example 2 over 1 s, Gauss-Seidel against Jacobi (mm
    apart, tests/test_engines.py): the comparison's own folder."""
    root = tmp_path_factory.mktemp("compare")
    for name, options in (("gs", []), ("jacobi", ["--algorithm", "jacobi"])):
        assert cli_main(["run", str(artefacts["arrowhead.ssp"]), "--parameter-set", "example2", "--stop-time", "1",
                         "--no-figures", "--no-report", "--out", str(root / name), *options]) == 0
    assert cli_main(["compare", str(root / "gs"), str(root / "jacobi"), "--tolerance", "1e-6",
                     "--out", str(root / "cmp")]) == 1
    return root / "cmp"


def test_the_comparison_report_in_chromium(browser, comparison):
    """Its deviation figure holds compare.json's curves (a quad's position deviation and the
    largest of any variable, as stored) on a logarithmic axis, its table a row per common
    variable with the values of compare.json; offline, no console error."""
    import json

    stored = json.loads((comparison / "compare.json").read_text())
    assert sorted(p.name for p in comparison.iterdir()) == [MANIFEST, "compare.json", "deviation.png", "report.html"]
    page = browser.new_page(viewport={"width": 1200, "height": 900})
    page.set_default_timeout(120_000)
    errors, requests = [], []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("request", lambda r: requests.append(r.url))
    url = (comparison / "report.html").resolve().as_uri()
    try:
        page.goto(url)
        page.wait_for_function("document.querySelectorAll('.js-plotly-plot').length == 1")
        drawn = page.evaluate("""() => { const gd = document.getElementById('deviation');
            return {names: gd.data.map(t => t.name), y: gd.data.map(t => Array.from(t.y)),
                    x: Array.from(gd.data[0].x), type: gd._fullLayout.yaxis.type}; }""")
        curves = {k: v for k, v in stored["curves"].items() if k != "time"}
        assert drawn["names"] == list(curves) and drawn["type"] == "log"
        assert drawn["names"] == [f"{q} position (m)" for q in ("leader", "follower1", "follower2")] + ["any variable"]
        assert drawn["x"] == stored["curves"]["time"] and drawn["y"] == list(curves.values())
        assert max(curves["follower2 position (m)"]) > 1e-6 > min(curves["leader position (m)"][:2])
        table = page.evaluate("""() => Array.from(document.querySelectorAll('#comparison ~ table tr'))
            .slice(1).map(r => Array.from(r.cells).map(c => c.textContent))""")
        assert len(table) == len(stored["variables"]) and len(stored["over"]) > 0
        assert [row[0] for row in table] == [v["variable"] for v in stored["variables"]]
        first = stored["variables"][0]
        assert table[0][1] == f"{first['max_abs']:.3e}" and table[0][4] == f"{first['first_over']:.6g}"
        picture = np.asarray(Image.open(io.BytesIO(page.locator("#deviation").screenshot())).convert("RGB"))
        assert (picture.min(axis=2) < 200).mean() > 0.01                       # not blank
        assert errors == [] and set(requests) == {url}
    finally:
        page.close()
