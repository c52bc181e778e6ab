"""The viewer page and report.html in a real browser: headless Chromium (the system's, Debian's
`chromium`; .ci/run installs it) driven by Playwright. One browser and one server for the
module; a fresh page per test."""

import io
import json
import os
import shutil
import tomllib

import numpy as np
import pytest

import armnav

pytestmark = [pytest.mark.browser, pytest.mark.slow, pytest.mark.process]   # Chromium through Playwright; the viewer's worker
pytest.importorskip("starlette")
pytest.importorskip("uvicorn")
sync_api = pytest.importorskip("playwright.sync_api")

CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium" if os.path.exists("/usr/bin/chromium") else None)
if CHROMIUM is None:
    pytest.skip("no chromium on this machine (.ci/run installs Debian's)", allow_module_level=True)

from armnav.viewer.page import write_report  # noqa: E402
from armnav.viewer.server import Running  # noqa: E402

ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run"]
EXAMPLES = os.path.join(os.path.dirname(__file__), "..", "examples")
TIMEOUT = 60_000   # ms; a generous cap for a loaded machine, never a speed assertion
FIRST_ARMS = 300_000   # ms: the first run of several arms may compile their kernel (~70 s cold on 2 busy cores)


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


@pytest.fixture(scope="module")
def server():
    with Running(budget=30.0) as srv:
        yield srv


class Page:
    """A browser page on the viewer, with its console errors collected."""

    def __init__(self, page, url):
        self.page, self.url, self.errors = page, url, []
        page.on("console", lambda m: m.type == "error" and self.errors.append(m.text))
        page.on("pageerror", lambda e: self.errors.append(str(e)))

    def open(self):
        self.page.goto(self.url)
        self.wait_runs(1)
        return self

    def runs(self) -> int:
        return int(self.page.evaluate("+(document.body.dataset.runs || 0)"))

    def wait_runs(self, n, timeout=TIMEOUT):
        self.page.wait_for_function(f"+(document.body.dataset.runs || 0) >= {n}", timeout=timeout)

    def wait_done(self):
        """Until the newest request has been answered (good or not)."""
        self.page.wait_for_function("document.body.dataset.state === 'idle' && "
                                    "+document.body.dataset.done > 0", timeout=TIMEOUT)

    def testid(self, name):
        return self.page.locator(f"[data-testid='{name}']")

    def arm(self) -> str:
        return self.testid("arm").get_attribute("points")

    def drag(self, name, dx, dy):
        box = self.testid(name).bounding_box()
        x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
        m = self.page.mouse
        m.move(x, y)
        m.down()
        for k in range(1, 6):
            m.move(x + dx * k / 5, y + dy * k / 5)
        m.up()

    def js(self, expr):
        return self.page.evaluate(expr)


@pytest.fixture
def view(browser, server):
    page = browser.new_page(viewport={"width": 1200, "height": 900})
    yield Page(page, server.url)
    page.close()


def test_page_loads_without_console_errors_and_shows_reached(view):
    view.open()
    assert view.testid("status").text_content() == "reached"
    assert "reached the target through all 4 landmarks" in view.testid("message").text_content()
    for name in ("landmark-1", "landmark-2", "landmark-3", "landmark-4", "target", "base", "time-slider", "play"):
        assert view.testid(name).count() == 1, name
    assert view.testid("landmark-5").count() == 0 and view.testid("obstacle-1").count() == 0
    assert view.errors == []


def test_screenshot_is_not_blank(view):
    from PIL import Image
    view.open()
    png = view.testid("workspace").screenshot()
    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    background = np.array([252, 252, 252])
    drawn = np.any(np.abs(img - background) > 30, axis=2)
    assert drawn.mean() > 0.01                                   # something is drawn ...
    dark = np.all(img < 60, axis=2)                               # ... the arm and the base,
    green = (img[..., 1] > 120) & (img[..., 0] < 90) & (img[..., 2] < 90)   # the path,
    blue = (img[..., 2] > 150) & (img[..., 0] < 90)               # the landmarks
    assert dark.sum() > 300 and green.sum() > 100 and blue.sum() > 50


def test_slider_moves_the_arm(view):
    view.open()
    run = view.js("window.armnav.run")
    slider = view.testid("time-slider")
    end = view.arm()
    slider.focus()
    view.page.keyboard.press("Home")
    start = view.arm()
    assert start != end
    first = np.array([[float(v) for v in p.split(",")] for p in start.split()])
    assert first.shape == (7, 2)
    assert view.testid("clock").text_content().startswith("t =     0.000   mode 1: heading to LM1")
    view.page.keyboard.press("ArrowRight")
    assert view.arm() != start
    assert slider.input_value() == "1"
    assert run["t"][1] > 0 and view.testid("clock").text_content().startswith(f"t = {run['t'][1]:9.3f}   mode ")
    # the drawn start pose is frame 0 of the run, mapped to the screen to scale
    flat = np.array(run["joint_positions"][0]).reshape(-1, 2)
    lengths_px = np.hypot(*np.diff(first, axis=0).T)
    lengths = np.hypot(*np.diff(flat, axis=0).T)
    np.testing.assert_allclose(lengths_px / lengths, (lengths_px / lengths).mean(), rtol=0.03)
    # the plots are linked: a click on L_p's plot seeks there
    box = view.testid("plot-lyapunov").bounding_box()
    view.page.mouse.click(box["x"] + box["width"] * 0.6, box["y"] + box["height"] / 2)
    frame = int(slider.input_value())
    assert 0.45 * 399 < frame < 0.75 * 399
    cursor = float(view.page.locator("#plot-margin .cursor").get_attribute("x1"))
    assert cursor == pytest.approx(float(view.page.locator("#plot-lyapunov .cursor").get_attribute("x1")))


def test_dragging_landmark_1_reruns_and_updates_the_status(view):
    view.open()
    before = view.js("window.armnav.run")
    runs = view.runs()
    view.drag("landmark-1", -60, 40)      # left and down on screen: x smaller, y smaller
    view.wait_runs(runs + 1)
    after = view.js("window.armnav.run")
    old, new = before["scenario"]["landmarks"][0]["center"], after["scenario"]["landmarks"][0]["center"]
    assert new[0] < old[0] - 1 and new[1] < old[1] - 0.5
    assert view.js("window.armnav.scenario.landmarks[0].center") == new
    assert after["message"] != before["message"]
    assert view.testid("status").text_content() == after["status"]
    assert view.testid("message").text_content() == after["message"]
    assert view.errors == []


def test_target_out_of_reach_shows_the_error_and_keeps_the_old_run(view):
    view.open()
    arm, runs = view.arm(), view.runs()
    box = view.testid("workspace").bounding_box()
    target = view.testid("target").bounding_box()
    # to the workspace's top-left corner: beyond the arm's reach circle
    view.drag("target", box["x"] + 8 - target["x"] - target["width"] / 2, box["y"] + 8 - target["y"] - target["height"] / 2)
    view.wait_done()
    err = view.testid("error")
    assert err.is_visible()
    assert err.text_content().startswith("`target.center` = [") and "is out of reach" in err.text_content()
    assert view.testid("status").text_content() == "reached"    # the last good run stays
    assert view.arm() == arm and view.runs() == runs
    assert "invalid" in view.testid("target").get_attribute("class")


def test_form_edit_reruns_and_bad_values_show_the_message_beside_the_field(view):
    view.open()
    runs = view.runs()
    gain = view.testid("field-control.gain")
    gain.fill("abc")
    gain.press("Enter")
    view.wait_done()
    assert view.testid("error-control.gain").text_content() == "`control.gain` must be a number, got 'abc'"
    assert view.runs() == runs
    gain.fill("1e400")    # past float64: the message quotes what was typed, not JSON's null
    gain.press("Enter")
    view.wait_done()
    assert view.testid("error-control.gain").text_content() == "`control.gain` must be a number, got '1e400'"
    gain.fill("0.1")
    gain.press("Enter")
    view.wait_runs(runs + 1)
    assert view.testid("error-control.gain").text_content() == ""
    assert view.js("window.armnav.run.scenario.control.gain") == 0.1
    # a choice from the schema
    view.testid("field-control.switching").select_option("paper")
    view.wait_runs(runs + 2)
    assert view.js("window.armnav.run.summary.switching") == "paper"


def test_remove_and_add_landmarks_and_obstacles(view):
    view.open()
    runs = view.runs()
    view.testid("remove-landmark-4").click()
    view.wait_runs(runs + 1)
    assert view.js("window.armnav.run.n_landmarks") == 3 and view.testid("landmark-4").count() == 0
    view.testid("add-landmark").click()
    view.wait_runs(runs + 2)
    assert view.js("window.armnav.run.n_landmarks") == 4 and view.testid("landmark-4").count() == 1
    view.testid("add-obstacle").click()
    view.wait_done()
    assert view.testid("obstacle-1").count() == 1
    assert view.js("window.armnav.scenario.obstacles.length") == 1


def test_newer_edit_supersedes_the_older_request(view):
    view.open()
    runs = view.runs()
    state = view.js("""() => {
        const sc = window.armnav.scenario;
        sc.control.gain = 0.06; window.armnav.rerun();
        const running = !document.querySelector("[data-testid=running]").hidden;
        sc.control.gain = 0.07; return window.armnav.rerun().then((ok) => [running, ok]);
    }""")
    assert state == [True, True]
    assert view.js("window.armnav.run.scenario.control.gain") == 0.07
    assert view.runs() == runs + 1          # the older request was dropped, not drawn
    assert view.testid("running").is_hidden()
    assert view.errors == []                # an aborted request is not an error


def test_download_and_load_toml(view, paper, tmp_path):
    view.open()
    with view.page.expect_download() as dl:
        view.testid("download").click()
    text = open(dl.value.path()).read()
    assert armnav.from_dict(tomllib.loads(text)) == paper
    runs = view.runs()
    example = open(os.path.join(EXAMPLES, "obstacle.toml")).read()
    short = tmp_path / "obstacle.toml"   # a short run
    short.write_text(example.replace("t_final = 500.0", "t_final = 1.0"))
    view.testid("load-file").set_input_files(str(short))
    view.wait_runs(runs + 1)
    assert view.testid("obstacle-1").count() == 1
    assert view.js("window.armnav.run.summary.n_obstacles") == 1
    assert view.js("window.armnav.run.summary.final_time") == 1.0
    assert view.testid("plot-clearance").count() == 1


def test_play_advances_the_frames(view):
    view.open()
    slider = view.testid("time-slider")
    view.testid("play").click()             # from the end: starts over
    view.page.wait_for_function("+document.querySelector('[data-testid=time-slider]').value > 5", timeout=TIMEOUT)
    view.testid("play").click()             # pause
    frame = int(slider.input_value())
    assert 5 < frame < 399


def test_report_opens_from_file_with_the_network_blocked_and_plays(browser, paper_reach, tmp_path):
    path = write_report(paper_reach, tmp_path / "report.html")
    page = browser.new_page()
    asked = []

    def block(route):
        if not route.request.url.startswith("file://"):
            asked.append(route.request.url)
        route.abort() if not route.request.url.startswith("file://") else route.continue_()
    page.route("**/*", block)
    view = Page(page, path.as_uri())
    view.open()
    assert view.testid("status").text_content() == "reached"
    assert view.testid("editor").is_hidden() and view.testid("landmark-1").count() == 1
    end = view.arm()
    view.testid("play").click()
    page.wait_for_function("+document.querySelector('[data-testid=time-slider]').value > 5", timeout=TIMEOUT)
    assert view.arm() != end
    # dragging does nothing in a report
    view.testid("play").click()
    view.drag("landmark-1", -50, 30)
    assert page.evaluate("window.armnav.scenario.landmarks[0].center") == [26.0, 10.0]
    assert asked == [] and view.errors == []
    page.close()


def test_no_two_labels_of_a_plot_overlap(browser, paper_reach, tmp_path):
    """The plots' title, tick labels and axis labels are drawn apart (the "1.3e+3" tick used to
    run into the "L_p (log)" title), in the viewer's page as in report.html."""
    page = browser.new_page()
    page.goto(write_report(paper_reach, tmp_path / "report.html").as_uri())
    page.wait_for_selector("[data-testid=plot-lyapunov] text")
    overlaps = page.evaluate("""() => {
      const out = [];
      for (const plot of document.querySelectorAll("#plots svg")) {
        const boxes = [...plot.querySelectorAll("text")].map((t) => [t.textContent, t.getBoundingClientRect()]);
        for (let i = 0; i < boxes.length; i++) for (let j = i + 1; j < boxes.length; j++) {
          const [a, p] = boxes[i], [b, q] = boxes[j];
          if (p.left < q.right && q.left < p.right && p.top < q.bottom && q.top < p.bottom)
            out.push(`${plot.id}: ${a} / ${b}`);
        }
      }
      return out;
    }""")
    assert overlaps == []


def test_the_clearance_plot_shows_and_marks_the_runs_own_minimum(view):
    view.open()
    runs = view.runs()
    view.js("""() => {
        const sc = JSON.parse(JSON.stringify(window.armnav.scenario));
        sc.obstacles = [{center: [22.0, 4.0], radius: 0.7}];
        return window.armnav.setScenario(sc);
    }""")
    view.wait_runs(runs + 1)
    low = view.js("window.armnav.run.clearance_min.value")
    assert low == pytest.approx(view.js("window.armnav.run.summary.min_clearance"))
    dot = view.testid("clearance-min")
    assert dot.count() == 1
    assert dot.locator("title").text_content().startswith(f"min clearance {float(f'{low:.4g}'):g}")
    # the mark is the plot's lowest point: no frame's clearance is drawn below it
    assert view.js("Math.min(...window.armnav.run.clearance)") >= low - 1e-12


# -- several arms: adding and removing arms, landmarks, obstacles --------------------------------

def open_two_arms(view):
    """The page on examples/two_arms.toml, loaded through the form's file input."""
    view.open()
    runs = view.runs()
    view.testid("load-file").set_input_files(os.path.join(EXAMPLES, "two_arms.toml"))
    view.wait_runs(runs + 1, FIRST_ARMS)
    assert view.js("window.armnav.run.arms.length") == 2
    return view


def downloaded(view, run_in=None):
    """The scenario the page's "download TOML" gives, read back by the loader; with ``run_in`` (a
    folder) also run by `armnav run --no-plots` there, which must exit 0."""
    with view.page.expect_download() as dl:
        view.testid("download").click()
    text = open(dl.value.path()).read()
    if run_in is not None:
        from armnav.cli.commands import main
        (run_in / "scenario.toml").write_text(text)
        assert main(["run", str(run_in / "scenario.toml"), "--out", str(run_in / "out"), "--no-plots"]) == 0
    return armnav.from_dict(tomllib.loads(text))


def test_add_an_arm_to_the_paper_example_and_remove_it_again(view, paper, tmp_path):
    view.open()
    runs = view.runs()
    assert view.testid("arm-1-base").count() == 0
    assert view.testid("add-arm").text_content() == "add an arm"
    view.testid("add-arm").click()
    view.wait_runs(runs + 1, FIRST_ARMS)
    run = view.js("window.armnav.run")
    assert len(run["arms"]) == 2 and run["status"] in ("reached", "stalled", "timeout", "failed")
    sc = view.js("window.armnav.scenario")
    assert "arm" not in sc and "landmarks" not in sc and "gain" not in sc["control"]
    assert [a["gain"] for a in sc["arms"]] == [paper.control.gain] * 2
    assert sc["arms"][0]["base"] == list(paper.arm.base) and sc["arms"][1]["base"] != sc["arms"][0]["base"]
    for name in ("arm-1-base", "arm-2-base", "arm-2-landmark-4", "arm-2-target", "arm-1", "arm-2", "remove-arm-2"):
        assert view.testid(name).count() == 1, name
    assert view.testid("arms-note").text_content().startswith("2 arms")
    back = downloaded(view, tmp_path)
    assert back.n_arms == 2 and back.arms[0] == paper.replace(tables={})
    assert len(json.loads((tmp_path / "out" / "summary.json").read_text())["arms"]) == 2
    assert back.to_dict()["arms"] == sc["arms"]
    # remove arm 2: one arm of [[arms]] stays (no remove button on the last one), and loads back
    view.testid("remove-arm-2").click()
    view.wait_runs(runs + 2)
    assert view.js("window.armnav.run.arms.length") == 1
    assert view.testid("arm-2-base").count() == 0 and view.testid("remove-arm-1").count() == 0
    back = downloaded(view)
    assert back.n_arms == 1 and back.arms[0] == paper.replace(tables={})
    assert view.errors == []


def test_add_and_remove_a_landmark_of_arm_2(view):
    open_two_arms(view)
    runs = view.runs()
    start = view.js("window.armnav.run.arms[1].end_effector[0]")
    target = view.js("window.armnav.scenario.arms[1].target.center")
    assert view.testid("arm-2-landmark-1").count() == 0
    view.testid("arm-2-add-landmark").click()
    view.wait_runs(runs + 1)
    run = view.js("window.armnav.run")
    assert [a["n_landmarks"] for a in run["arms"]] == [1, 1]
    lm = view.js("window.armnav.scenario.arms[1].landmarks[0].center")
    np.testing.assert_allclose(lm, (np.array(start) + target) / 2, atol=2e-3)   # halfway from its start
    assert run["scenario"]["arms"][1]["landmarks"][0]["center"] == lm
    assert view.testid("arm-2-landmark-1").count() == 1 and view.testid("arm-1-landmark-1").count() == 1
    assert downloaded(view).arms[1].landmarks[0].center == tuple(lm)
    view.testid("arm-2-remove-landmark-1").click()
    view.wait_runs(runs + 2)
    assert [a["n_landmarks"] for a in view.js("window.armnav.run.arms")] == [1, 0]
    assert view.testid("arm-2-landmark-1").count() == 0 and view.testid("arm-1-landmark-1").count() == 1
    assert view.errors == []


def test_add_an_obstacle_among_several_arms(view):
    open_two_arms(view)
    runs = view.runs()
    view.testid("add-obstacle").click()
    view.wait_runs(runs + 1)       # a good run: the obstacle keeps clear of both arms at the start
    run = view.js("window.armnav.run")
    assert len(run["scenario"]["obstacles"]) == 1 and len(run["arms"]) == 2
    assert view.testid("obstacle-1").count() == 1 and view.testid("plot-clearance").count() == 1
    assert downloaded(view).obstacles[0].center == tuple(run["scenario"]["obstacles"][0]["center"])
    view.testid("remove-obstacle-1").click()
    view.wait_runs(runs + 2)
    assert view.testid("obstacle-1").count() == 0
    assert view.errors == []


def test_bad_arm_edits_show_the_servers_message(view):
    open_two_arms(view)
    runs = view.runs()
    base = view.testid("field-arms[1].base")
    base.fill("[0.5, 0.3]")         # arm 2's base onto arm 1's first link
    base.press("Enter")
    view.wait_done()
    err = view.testid("error-arms[1].base").text_content()
    assert err.startswith("`arms[") and "overlap at the start" in err, err
    assert view.runs() == runs and view.js("window.armnav.run.scenario.arms[1].base") == [3.5, 0.0]
    base.fill("[3.5, 0.0]")
    base.press("Enter")
    view.wait_runs(runs + 1)
    assert view.testid("error-arms[1].base").text_content() == ""
    # a scenario the loader refuses cannot take another arm: the message under "add an arm"
    gain = view.testid("field-arms[0].gain")
    gain.fill("abc")
    gain.press("Enter")
    view.wait_done()
    view.testid("add-arm").click()
    view.page.wait_for_function("document.querySelector('[data-testid=error-arms]').textContent !== ''", timeout=TIMEOUT)
    assert view.testid("error-arms").text_content() == "`arms[0].gain` must be a number, got 'abc'"
    assert view.js("window.armnav.scenario.arms.length") == 2
    done = int(view.js("document.body.dataset.done"))
    gain.fill("1.0")
    gain.press("Enter")
    view.wait_runs(runs + 2)
    # a run refused after the form was rebuilt (a landmark added to arms that overlap): its
    # message on the rebuilt form's line, not on the one the click came from
    view.js("window.armnav.scenario.arms[1].base = [0.5, 0.3]")
    view.testid("arm-2-add-landmark").click()
    view.page.wait_for_function("document.querySelector('[data-testid=arm-2-error-landmarks]').textContent !== ''",
                                timeout=TIMEOUT)
    # past the gain field's typing pause (600 ms): no late run of that edit, committed by its Enter,
    # put its refusal on the old form's line and wiped this one (a fast server answered first)
    view.page.wait_for_timeout(1000)
    view.wait_done()
    assert "overlap at the start" in view.testid("arm-2-error-landmarks").text_content()
    assert int(view.js("document.body.dataset.done")) == done + 2   # the Enter's run and the click's, no third
    assert view.runs() == runs + 2
    assert [e for e in view.errors if "status of 422" not in e] == []   # the browser logs each 422; nothing else


# -- issue 26's geometry: polygons, walls, the workspace box, the links' radius ------------------

FIRST_WORLD = 300_000   # ms: the first run among polygons and walls compiles their terms' kernel in the worker


def world(sc):
    """The paper's example with a polygon, a wall and the workspace box, the links 0.3 thick."""
    from dataclasses import replace
    return sc.replace(arm=replace(sc.arm, link_radius=0.3),
                      polygons=(armnav.Polygon([(-4.0, 18.0), (-1.0, 18.0), (-1.0, 21.0), (-4.0, 21.0)], safety=0.2),),
                      walls=(armnav.Wall([(-30.0, 0.0), (-25.0, 10.0)]),),
                      workspace=armnav.Workspace([[-40.0, 40.0], [-10.0, 45.0]]))


def screen_map(view):
    """World -> the workspace's SVG coordinates, read off the drawn box (its bounds are known)."""
    box = view.testid("workspace-box")
    x, y, w, h = (float(box.get_attribute(a)) for a in ("x", "y", "width", "height"))
    k = w / 80.0
    assert h == pytest.approx(55.0 * k)                      # one scale for x and y
    return k, lambda p: (x + k * (p[0] + 40.0), y + k * (45.0 - p[1]))


def svg_points(locator):
    return [tuple(map(float, p.split(","))) for p in locator.get_attribute("points").split()]


def open_world(view, paper):
    view.open()
    runs = view.runs()
    view.page.evaluate("(sc) => { window.armnav.setScenario(sc); }", json.loads(json.dumps(world(paper).to_dict())))
    view.wait_runs(runs + 1, FIRST_WORLD)
    return view


def test_polygons_walls_the_box_and_the_links_radius_are_drawn(view, paper):
    open_world(view, paper)
    sc = world(paper)
    k, to_screen = screen_map(view)
    polygon, wall = view.testid("obstacle-1"), view.testid("obstacle-2")
    assert polygon.get_attribute("data-kind") == "polygon" and wall.get_attribute("data-kind") == "wall"
    np.testing.assert_allclose(svg_points(polygon), [to_screen(v) for v in sc.polygons[0].vertices], atol=0.051)
    np.testing.assert_allclose(svg_points(wall), [to_screen(v) for v in sc.walls[0].segment], atol=0.051)
    # the links' radius: a stroke 2r wide along the links, moving with them
    body = view.testid("arm-body")
    assert float(body.get_attribute("stroke-width")) == pytest.approx(2 * 0.3 * k)
    assert body.get_attribute("points") == view.arm()
    view.testid("time-slider").focus()
    view.page.keyboard.press("Home")
    assert body.get_attribute("points") == view.arm()
    # the form: the polygon's and the wall's own keys, the box in [workspace]
    assert view.testid("field-obstacles[0].polygon").count() == 1 and view.testid("field-obstacles[0].radius").count() == 0
    assert view.testid("field-obstacles[1].segment").count() == 1
    assert json.loads(view.testid("field-workspace.bounds").input_value()) == [[-40.0, 40.0], [-10.0, 45.0]]
    assert view.errors == []


def test_dragging_a_polygon_moves_every_vertex_and_reruns(view, paper):
    open_world(view, paper)
    sc = world(paper)
    k, _ = screen_map(view)
    k *= view.testid("workspace").bounding_box()["width"] / 640   # CSS pixels per world unit (the viewBox is 640 wide)
    runs = view.runs()
    view.drag("obstacle-1", 40, -30)          # right and up on screen: x larger, y larger
    view.wait_runs(runs + 1)
    moved = view.js("window.armnav.scenario.obstacles[0].polygon")
    shift = np.array(moved) - np.array(sc.polygons[0].vertices)
    np.testing.assert_allclose(shift, np.broadcast_to(shift[0], shift.shape), atol=1.5e-3)   # rigidly (round3)
    np.testing.assert_allclose(shift[0], [40 / k, 30 / k], rtol=0.05)
    run = view.js("window.armnav.run")
    assert run["scenario"]["obstacles"][0]["polygon"] == moved               # the server ran the moved polygon
    assert json.loads(view.testid("field-obstacles[0].polygon").input_value()) == moved
    # a wall drags whole too
    view.drag("obstacle-2", -20, 0)
    view.wait_runs(runs + 2)
    ends = np.array(view.js("window.armnav.run.scenario.obstacles[1].segment")) - np.array(sc.walls[0].segment)
    np.testing.assert_allclose(ends, [[-20 / k, 0.0]] * 2, atol=0.002 + 0.05 * 20 / k)
    assert view.errors == []


def test_a_report_draws_the_world(browser, view, paper, tmp_path):
    """report.html of a run among polygons and walls (the viewer's run, inlined as a report)."""
    from armnav.viewer.page import render
    open_world(view, paper)
    run = view.js("window.armnav.run")
    path = tmp_path / "report.html"
    path.write_text(render("report", run=run))
    page = browser.new_page(viewport={"width": 1200, "height": 900})
    report = Page(page, path.as_uri()).open()
    assert report.testid("obstacle-1").get_attribute("data-kind") == "polygon"
    assert report.testid("obstacle-2").get_attribute("data-kind") == "wall"
    assert report.testid("workspace-box").is_visible() and report.testid("arm-body").count() == 1
    assert report.errors == []
    page.close()


def test_add_a_polygon_and_a_wall_and_remove_them(view, paper):
    open_world(view, paper)
    runs = view.runs()
    view.testid("add-polygon").click()
    view.wait_runs(runs + 1, FIRST_WORLD)     # placed clear of the arm, inside the box: a good run
    added = view.js("window.armnav.run.scenario.obstacles")
    assert [next(k for k in ("center", "polygon", "segment") if k in o) for o in added] == ["polygon", "polygon", "segment"]
    assert view.testid("obstacle-3").get_attribute("data-kind") == "polygon"   # the page's list: the new one last
    view.testid("add-wall").click()
    view.wait_runs(runs + 2)
    assert view.testid("obstacle-4").get_attribute("data-kind") == "wall"
    assert len(view.js("window.armnav.run.scenario.obstacles")) == 4
    view.testid("remove-obstacle-4").click()
    view.wait_runs(runs + 3)
    view.testid("remove-obstacle-3").click()
    view.wait_runs(runs + 4)
    assert view.testid("obstacle-3").count() == 0 and len(view.js("window.armnav.run.scenario.obstacles")) == 2
    assert view.errors == []
