"""Browser tests of the web explorer: a real Panel server, Debian's headless Chromium (Playwright).

Screenshots are kept under artifacts/screenshots/.  Skipped when panel, playwright or chromium is
missing (``bash scripts/test.sh`` installs them)."""

from __future__ import annotations

import io
import json
import os
import re
import socket
import subprocess
import sys
import time
import urllib.parse
import urllib.request
from pathlib import Path

import pytest

pytest.importorskip("panel")
pytest.importorskip("playwright")
Image = pytest.importorskip("PIL.Image")
ImageChops = pytest.importorskip("PIL.ImageChops")

from conftest import CHROMIUM  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHOTS = ROOT / "artifacts" / "screenshots"
LOGS = ROOT / "artifacts" / "logs"
PAPER_N2 = 0.0406665          # both fluids, rigid vessel, n = 2: Table 2 prints 0.04(067)

pytestmark = pytest.mark.skipif(not os.path.exists(CHROMIUM), reason="Debian chromium not installed")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(port: int, *extra: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "app", "--port", str(port), *extra], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.time() + 90
    while time.time() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"server exited: {proc.stdout.read()}")
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=5) as r:
                if r.status == 200:
                    return proc
        except OSError:
            time.sleep(0.3)
    proc.kill()
    raise RuntimeError("server did not start")


def stop_server(proc: subprocess.Popen) -> None:
    proc.terminate()
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(5)


def serving(*extra: str):
    """The explorer on a free port for the duration of a fixture: yields its URL.  Its output goes
    to ``artifacts/server-<port>.log`` as it comes (a pipe nobody reads would block the server once
    64 KB of log had piled up, and the log says what a failed test's server did)."""
    import threading

    port = free_port()
    proc = start_server(port, *extra)
    LOGS.mkdir(parents=True, exist_ok=True)
    path = LOGS / f"server-{port}.log"

    def drain() -> None:
        with open(path, "w") as f:
            for line in proc.stdout:
                f.write(line)
                f.flush()

    threading.Thread(target=drain, daemon=True).start()
    try:
        yield f"http://127.0.0.1:{port}/"
    finally:
        stop_server(proc)


@pytest.fixture(scope="module")
def server():
    yield from serving()


def shot(page, name: str, locator=None) -> bytes:
    SHOTS.mkdir(parents=True, exist_ok=True)
    target = locator if locator is not None else page
    return target.screenshot(path=str(SHOTS / f"{name}.png"))


def abs_nd(page) -> float:
    return float(page.locator(".md-readout .md-abs-nd").inner_text())


def wait_readout(page, n: int, timeout: float = 60_000) -> float:
    page.locator(".md-readout div", has_text=f"n = {n},").wait_for(timeout=timeout)
    page.locator(".md-readout .md-abs-nd").wait_for(timeout=timeout)
    return abs_nd(page)


def wait_field(page, timeout: float = 60_000) -> None:
    """Until the field shows the readout's root (its caption names the readout's |ω| a1²/ν) and
    says nothing is computing: a 'computing…' message appears only once its work has taken
    BUSY_AFTER_S, so the messages alone do not tell a field that has not started yet."""
    page.locator(".md-field canvas").first.wait_for(timeout=timeout)
    deadline = time.time() + timeout / 1000
    while time.time() < deadline:
        value = page.locator(".md-readout .md-abs-nd").first.inner_text().strip()
        caption = page.locator(".md-field-caption div").first.inner_text()
        status = page.locator(".md-status div").first.inner_text()
        if value and f"= {value}." in caption and "computing field" not in status:
            return
        page.wait_for_timeout(200)
    raise AssertionError("field view did not finish")


TABS = ("3-D", "Sweep", "Roots table", "Profiles", "Map", "Finite elements")


def open_every_tab(page, pause_ms: float) -> None:
    """Click each tab beside the field in turn, ``pause_ms`` on each (its content is built when shown)."""
    for tab in TABS:
        page.get_by_text(tab, exact=True).click()
        page.wait_for_timeout(pause_ms)


def difference(a: bytes, b: bytes) -> float:
    """Fraction of pixels that differ between two screenshots."""
    ia, ib = Image.open(io.BytesIO(a)).convert("RGB"), Image.open(io.BytesIO(b)).convert("RGB")
    if ia.size != ib.size:
        return 1.0
    diff = ImageChops.difference(ia, ib).convert("L").point(lambda v: 255 if v > 16 else 0)
    return diff.histogram()[255] / (ia.size[0] * ia.size[1])


def test_readout_shows_paper_value(server, page):
    page.goto(server)
    value = wait_readout(page, 2)
    assert abs(value - PAPER_N2) < 5e-7, value
    text = page.locator(".md-readout div").first.inner_text()
    assert "overdamped" in text and "index 0" in text
    caption = page.locator(".md-spectrum-caption div").first
    caption.wait_for()
    assert "overdamped" in caption.inner_text() and "misprint" in caption.inner_text()
    shot(page, "app-initial")


def test_slider_changes_spectrum_readout_and_field(server, page):
    page.goto(server)
    before = wait_readout(page, 2)
    wait_field(page)
    page.wait_for_timeout(500)
    spec0 = shot(page, "spectrum-before", page.locator(".md-spectrum"))
    field0 = shot(page, "field-before", page.locator(".md-field"))
    handle = page.locator(".md-slider-gap_um .noUi-handle").first
    box = handle.bounding_box()
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.mouse.down()
    for dx in range(10, 90, 10):          # a real drag: intermediate values arrive first
        page.mouse.move(box["x"] + dx, box["y"] + box["height"] / 2)
        page.wait_for_timeout(30)
    page.mouse.up()
    label = page.locator(".md-slider-gap_um .bk-slider-title").first
    final = label.inner_text()
    assert "9.50" not in final
    deadline = time.time() + 60
    value = before
    while time.time() < deadline:       # wait for the final value's readout
        value = abs_nd(page)
        if value != before and "computing" not in page.locator(".md-status div").first.inner_text():
            break
        page.wait_for_timeout(200)
    assert value != before
    wait_field(page)
    page.wait_for_timeout(800)
    spec1 = shot(page, "spectrum-after-slider", page.locator(".md-spectrum"))
    field1 = shot(page, "field-after-slider", page.locator(".md-field"))
    assert difference(spec0, spec1) > 0.001
    assert difference(field0, field1) > 0.001
    assert "a3=" in page.url                    # the state went into the URL
    shot(page, "app-after-slider")


def test_url_state_is_restored(server, page):
    page.goto(server + "?case=both&vessel=rigid&n=3&index=0&a3=1e-05&eta2=0.002")
    value = wait_readout(page, 3)
    assert abs(value - PAPER_N2) > 1e-3
    assert "4.50 µm" in page.locator(".md-slider-gap_um .bk-slider-title").first.inner_text()
    assert "2.00 mPa·s" in page.locator(".md-slider-log_eta2 .bk-slider-title").first.inner_text()
    wait_field(page)
    shot(page, "app-url-state")


def test_invalid_url_is_reported(server, page):
    page.goto(server + "?n=abc&E1=-5&case=bogus")
    value = wait_readout(page, 2)
    assert abs(value - PAPER_N2) < 5e-7          # defaults used
    status = page.locator(".md-status div").first.inner_text()
    assert "n must be an integer" in status
    assert "E1 must be positive" in status
    assert "case must be one of" in status
    shot(page, "app-invalid-url")
    page.wait_for_timeout(500)
    assert "abc" not in page.url                 # replaced by the default


def test_downloads_and_tap_selection(server, page):
    page.goto(server)
    wait_readout(page, 2)
    page.get_by_text("Roots table", exact=True).click()
    # the table itself: rows of roots, the selected n = 2's lowest to 10 digits
    page.locator(".md-roots-table .slick-cell", has_text="overdamped").first.wait_for(timeout=30_000)
    page.locator(".md-roots-table .slick-cell", has_text="0.0406664571").first.wait_for(timeout=5_000)
    with page.expect_download() as d:
        page.locator(".md-roots a", has_text="Download CSV").click()
    text = Path(d.value.path()).read_text()
    assert text.startswith("n,index,") and "overdamped" in text
    with page.expect_download() as d:
        page.locator(".md-roots a", has_text="Download JSON").click()
    assert '"modes"' in Path(d.value.path()).read_text()
    shot(page, "app-roots-table")
    page.get_by_text("Mode field", exact=True).click()
    wait_field(page)
    with page.expect_download() as d:
        page.get_by_text("Download field (NPZ)").click()
    import json

    import numpy as np
    f = np.load(d.value.path())
    assert int(f["n"]) == 2 and abs(abs(complex(f["omega_nd"])) - PAPER_N2) < 5e-7
    assert json.loads(str(f["configuration"]))["case"] == "both"


# The page position of the lowest root of circumferential number n in the spectrum (Bokeh's views map
# data to canvas pixels; the canvas' bounding box gives the page offset).
POINT_JS = """
(n) => {
  for (const doc of Bokeh.documents) {
    const fig = doc.get_model_by_name('md-spectrum-figure');
    const src = doc.get_model_by_name('md-lowest');
    if (!fig || !src) continue;
    const view = Bokeh.index.find_one(fig);
    const d = src.data, get = (k) => Array.from(d instanceof Map ? d.get(k) : d[k]);
    const i = get('n').indexOf(n);
    if (view == null || i < 0) return null;
    const frame = view.frame;
    const xs = frame.x_scale ?? frame.x_scales.get('default');
    const ys = frame.y_scale ?? frame.y_scales.get('default');
    const box = view.canvas_view.el.getBoundingClientRect();
    return {x: box.left + xs.compute(get('n')[i]), y: box.top + ys.compute(get('y')[i])};
  }
  return null;
}
"""


# Wraps the paint of the spectrum's and the complex plane's plot views: window.__paints lists
# [figure name, start, end] on the page's clock.
PAINTS_JS = """
() => {
  window.__paints = [];
  for (const doc of Bokeh.documents) {
    for (const name of ['md-spectrum-figure', 'md-complex-plane-figure']) {
      const fig = doc.get_model_by_name(name);
      const view = fig && Bokeh.index.find_one(fig);
      if (view == null || view.__md_paint) continue;
      const paint = view._actual_paint.bind(view);
      view._actual_paint = (...args) => {
        const t = performance.now();
        const out = paint(...args);
        window.__paints.push([name, t, performance.now()]);
        return out;
      };
      view.__md_paint = true;
    }
  }
  return window.__paints.length === 0;
}
"""


def test_a_key_press_paints_the_spectrum_before_the_complex_plane(server, page):
    """After a slider step the spectrum (and the readout) are painted first, the complex plane in a
    later frame of its own (painted in the same frame, and first, it delayed the spectrum by 20-50
    ms); the plane does follow with the new roots."""
    page.goto(server)
    before = wait_readout(page, 2)
    wait_field(page)
    page.wait_for_timeout(1000)
    assert page.evaluate(PAINTS_JS)
    handle = page.locator(".md-slider-gap_um .noUi-handle").first
    handle.focus()
    handle.press("ArrowRight")
    page.wait_for_function("""() => ['md-spectrum-figure', 'md-complex-plane-figure'].every(
        (name) => window.__paints.some((p) => p[0] === name))""", timeout=30_000)
    paints = page.evaluate("() => window.__paints")
    spectrum, plane = (next(p for p in paints if p[0] == name)
                       for name in ("md-spectrum-figure", "md-complex-plane-figure"))
    assert spectrum[2] <= plane[1], paints
    assert abs_nd(page) != before


#: every custom property the page's stylesheets (documents and shadow roots, nested rules) and
#: inline styles define: [names starting with --bk-, how many custom properties were seen]
CUSTOM_PROPERTIES_JS = """() => {
  const bk = new Set(); let seen = 0;
  const declarations = (style) => {
    for (let i = 0; i < style.length; i++) {
      const name = style.item(i);
      if (name.startsWith('--')) { seen++; if (name.startsWith('--bk-')) bk.add(name); }
    }
  };
  const rules = (list) => {
    for (const rule of list) {
      if (rule.style) declarations(rule.style);
      if (rule.cssRules) rules(rule.cssRules);
    }
  };
  const sheets = (root) => {
    for (const sheet of [...root.styleSheets, ...(root.adoptedStyleSheets || [])]) {
      try { rules(sheet.cssRules); } catch (e) { bk.add('unreadable sheet ' + sheet.href); }
    }
  };
  const walk = (root) => {
    sheets(root);
    for (const el of root.querySelectorAll('*')) {
      if (el.style) declarations(el.style);
      if (el.shadowRoot) walk(el.shadowRoot);
    }
  };
  walk(document);
  return [[...bk], seen];
}"""


def test_bokehs_visual_css_lookups_are_skipped_and_no_stylesheet_defines_one(server, page):
    """app/static/visual_css.js answers BokehJS's per-attribute lookup of --bk-* custom properties
    with "" (what the lookup returns when none is defined: the model's value is used): exact only
    while no stylesheet or inline style of the page defines one, checked here on every tab, in the
    default and in the dark presentation page."""
    for url in (server, server + "?present=1&theme=dark"):
        page.goto(url)
        wait_readout(page, 2)
        wait_field(page)
        open_every_tab(page, 400)
        assert page.evaluate("window.__md_visual_css") == page.evaluate("Bokeh.version")
        assert page.evaluate("""() => Bokeh.require('core/visuals/visual').VisualProperties
            .prototype._get_css_value.call({obj: {el: document.body}, css_prefix: '--bk-'}, 'x')""") == ""
        defined, seen = page.evaluate(CUSTOM_PROPERTIES_JS)
        assert seen > 50      # the scan reads the sheets (the template's design tokens)
        assert defined == []


def test_tap_in_spectrum_selects_mode(server, page):
    page.goto(server)
    before = wait_readout(page, 2)
    page.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0")
    page.wait_for_timeout(500)
    point = page.evaluate(POINT_JS, 5)
    assert point is not None, "no n = 5 point in the spectrum"
    page.mouse.click(point["x"], point["y"])
    value = wait_readout(page, 5, timeout=30_000)
    assert value != before
    assert "index 0" in page.locator(".md-readout div").first.inner_text()
    deadline = time.time() + 10
    while "n=5" not in page.url and time.time() < deadline:
        page.wait_for_timeout(200)
    assert "n=5" in page.url
    shot(page, "app-tap-n5", page.locator(".md-spectrum"))


def test_three_d_view_renders(server, page):
    page.goto(server)
    wait_readout(page, 2)
    page.get_by_text("3-D", exact=True).click()
    caption = page.locator(".md-3d-caption div").first
    caption.wait_for()
    deadline = time.time() + 60
    while time.time() < deadline and not re.search(r"n = 2|disabled", caption.inner_text()):
        page.wait_for_timeout(200)
    text = caption.inner_text()
    if "disabled" in text:
        pytest.skip(f"no off-screen GL here: {text}")
    assert "n = 2" in text
    img = page.locator(".md-3d img").first
    img.wait_for()
    png = shot(page, "app-3d", img)
    im = Image.open(io.BytesIO(png)).convert("L")
    assert len(set(im.getextrema())) == 2 and im.getextrema()[0] < 128      # not blank


def test_sweep_runs_by_continuation(server, page):
    page.goto(server)
    wait_readout(page, 2)
    page.get_by_text("Sweep", exact=True).click()
    points = page.locator(".md-sweep input").nth(2)       # from, to, points
    points.fill("6")
    points.press("Enter")
    page.locator(".md-sweep button", has_text="Run sweep").click()
    page.locator(".md-sweep-info div", has_text="of 6 points").wait_for(timeout=90_000)
    assert "6 of 6 points" in page.locator(".md-sweep-info div").first.inner_text()
    shot(page, "app-sweep", page.locator(".md-sweep"))


def test_a_stack_of_layers_from_the_url_and_the_sidebar(server, page):
    """?stack=coated-ring solves the coated ring (a certified oscillatory n = 2 root, the solver's
    value), draws its field with the coating's outline, and the sidebar's choice goes back to
    the paper's case."""
    from solver import stack as stack_mod
    from solver.modes import find_modes
    from solver.params import PAPER

    expected = abs(find_modes(stack_mod.preset("coated-ring").replace(nu_reference=PAPER.nu2), 2, 1)
                   .modes[0].Omega)
    page.goto(server + "?stack=coated-ring&n=2")
    page.locator(".md-readout div", has_text="n = 2,").wait_for(timeout=60_000)
    deadline = time.time() + 60
    while time.time() < deadline and abs(abs_nd(page) - expected) > 5e-6 * expected:   # 6 digits shown
        page.wait_for_timeout(200)
    assert abs(abs_nd(page) - expected) <= 5e-6 * expected
    chosen = page.locator(".md-stack select").evaluate("s => s.options[s.selectedIndex].text")
    assert "coated ring" in chosen
    wait_field(page)
    shot(page, "app-stack-coated-ring")
    assert "stack=coated-ring" in page.evaluate("() => window.location.search")
    # back to the paper's case from the sidebar
    page.locator(".md-stack select").select_option(label="the paper's case (above)")
    deadline = time.time() + 60
    while time.time() < deadline and abs(abs_nd(page) - PAPER_N2) > 5e-7:
        page.wait_for_timeout(200)
    assert abs(abs_nd(page) - PAPER_N2) < 5e-7
    deadline = time.time() + 20          # the URL is written once the lowest roots are shown
    while time.time() < deadline and "stack=" in page.evaluate("() => window.location.search"):
        page.wait_for_timeout(200)
    assert "stack=" not in page.evaluate("() => window.location.search")


def test_a_stack_uploaded_as_json_is_solved(server, page):
    from solver import stack as stack_mod
    from solver.modes import find_modes

    path = str(ROOT / "examples" / "solid-core.json")
    expected = abs(find_modes(stack_mod.load(path), 2, 1).modes[0].Omega)
    page.goto(server)
    wait_readout(page, 2)
    page.locator(".md-stack-upload input[type=file]").set_input_files(path)
    deadline = time.time() + 60
    while time.time() < deadline and abs(abs_nd(page) - expected) > 5e-6 * expected:
        page.wait_for_timeout(200)
    assert abs(abs_nd(page) - expected) <= 5e-6 * expected
    chosen = page.locator(".md-stack select").evaluate("s => s.options[s.selectedIndex].text")
    assert "uploaded: solid-core (2 layers)" in chosen
    shot(page, "app-stack-uploaded")


def test_the_layer_editor_changes_a_layer_of_the_stack(server, page):
    """Coated ring: the coating's thickness dragged in the layer editor gives another root, and
    the edited stack goes into the URL as JSON."""
    page.goto(server + "?stack=coated-ring&n=2")
    page.locator(".md-readout div", has_text="n = 2,").wait_for(timeout=60_000)
    page.wait_for_timeout(1500)
    before = abs_nd(page)
    page.locator(".md-layer select").select_option(label="2: coating (solid)")
    page.wait_for_timeout(500)
    handle = page.locator(".md-layer-thickness .noUi-handle").first
    box = handle.bounding_box()
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.mouse.down()
    for dx in range(10, 60, 10):
        page.mouse.move(box["x"] + dx, box["y"] + box["height"] / 2)
        page.wait_for_timeout(30)
    page.mouse.up()
    deadline = time.time() + 60
    while time.time() < deadline and (abs_nd(page) == before
                                      or "computing" in page.locator(".md-status div").first.inner_text()):
        page.wait_for_timeout(200)
    assert abs_nd(page) != before
    deadline = time.time() + 20
    while time.time() < deadline and "stack=%7B" not in page.url:
        page.wait_for_timeout(200)
    assert "stack=%7B" in page.url and "edited" in urllib.parse.unquote(page.url)
    shot(page, "app-layer-editor")


def test_radial_profiles_with_interfaces_and_continuity(server, page):
    """The paper's Figs 5-7: fields against r at theta across every layer, the continuity of
    u_r, u_theta, sigma_rr, sigma_rtheta at each interface, and a CSV download."""
    page.goto(server)
    wait_readout(page, 2)
    page.get_by_text("Profiles", exact=True).click()
    caption = page.locator(".md-profiles-caption div").first
    caption.wait_for(timeout=60_000)
    deadline = time.time() + 60
    while time.time() < deadline and "n = 2" not in caption.inner_text():
        page.wait_for_timeout(200)
    assert "n = 2" in caption.inner_text() and "interfaces" in caption.inner_text()
    page.locator(".md-profiles-continuity td").first.wait_for()
    cells = [c for c in page.locator(".md-profiles-continuity td").all_inner_texts()
             if re.fullmatch(r"\d\.\de[-+]\d+", c)]
    assert len(cells) == 2 * 4 and max(float(c) for c in cells) < 1e-8      # 2 interfaces x 4 jumps
    page.locator(".md-profiles canvas").first.wait_for()
    shot(page, "app-profiles", page.locator(".md-profiles").first)
    with page.expect_download() as info:
        page.get_by_text("Download profiles (CSV)").click()
    text = Path(info.value.path()).read_text()
    # each column's unit in its header, the profile's theta and phase in columns of their own
    assert text.splitlines()[0].startswith("r_um,layer,theta_deg,phase_omega_t_rad,velocity_r [m/s]")
    assert len(text.splitlines()) == 1 + 3 * 64


def test_the_degenerate_pair_toggle_shows_the_sin_member(server, page):
    """Fig. 9: for n >= 1 the sin n theta member (the mode turned by pi/2n) on the cos member's
    colour scale; hidden for n = 0."""
    page.goto(server + "?quantity=vorticity")
    wait_readout(page, 2)
    wait_field(page)
    page.wait_for_timeout(500)
    cos_png = shot(page, "pair-cos", page.locator(".md-field canvas").first)
    page.locator(".md-pair").get_by_text("sin nθ member").click()
    caption = page.locator(".md-field-caption div").first
    deadline = time.time() + 60
    while time.time() < deadline and "sin nθ member" not in caption.inner_text():
        page.wait_for_timeout(200)
    assert "same colour scale" in caption.inner_text()
    wait_field(page)
    page.wait_for_timeout(800)
    sin_png = shot(page, "pair-sin", page.locator(".md-field canvas").first)
    assert difference(cos_png, sin_png) > 0.01
    shot(page, "app-pair", page.locator(".md-field").first)


def test_a_map_of_two_parameters(server, page):
    """Map tab: gap x E2/E1 of the selected root (continuation along rows), image with colour bar,
    CSV download."""
    page.goto(server + "?vessel=elastic")
    wait_readout(page, 2)
    page.get_by_text("Map", exact=True).click()
    for name, value in (("x-points", "4"), ("y-points", "3")):
        box = page.locator(f".md-map-{name} input")
        box.fill(value)
        box.press("Enter")
    page.locator(".md-map-run button").click()
    info = page.locator(".md-map-info div").first
    info.wait_for(timeout=60_000)
    deadline = time.time() + 120
    while time.time() < deadline and "3 × 4 points" not in info.inner_text():
        page.wait_for_timeout(300)
    assert "3 × 4 points, root 0 of n = 2" in info.inner_text() and "without a root" not in info.inner_text()
    page.locator(".md-map canvas").first.wait_for()
    page.wait_for_timeout(500)
    shot(page, "app-map", page.locator(".md-map").first)
    with page.expect_download() as dl:
        page.get_by_text("Download map (CSV)").click()
    lines = Path(dl.value.path()).read_text().splitlines()
    assert lines[0].startswith("gap [m],E2/E1,omega_re [rad/s]") and len(lines) == 1 + 12
    assert all(line.split(",")[-2] == "True" for line in lines[1:])     # every point certified


def test_the_fem_tab_verifies_the_selected_mode(server, page):
    """Finite elements in the browser: 'Verify this mode' on a coarse mesh gives the relative
    difference from the exact root and the table of modes; the JSON download carries them."""
    pytest.importorskip("skfem")
    page.goto(server + "?fem_mesh=coarse")
    wait_readout(page, 2)
    page.get_by_text("Finite elements", exact=True).click()
    page.locator(".md-fem-verify button").click()
    diff = page.locator(".md-fem-diff")
    diff.wait_for(timeout=120_000)
    assert float(diff.inner_text()) < 3e-2                 # coarse: ~1e-2 for both/rigid n = 2
    assert page.locator(".md-fem-table tr").count() >= 2
    shot(page, "app-fem", page.locator(".md-fem").first)
    with page.expect_download() as dl:
        page.get_by_text("Download (JSON)").click()
    data = json.loads(Path(dl.value.path()).read_text())
    assert data["verify"] and data["exact"]["n"] == 2 and data["modes"]


def test_the_fem_tab_shows_the_split_pair_fields(server, page):
    """An eccentric ring (coarse mesh, e / gap = 0.4 from the URL): 'Run geometry' gives the split
    and the two members' fields side by side (md-fem-fields: two plots), their roots as titles."""
    pytest.importorskip("skfem")
    page.goto(server + "?fem_mesh=coarse&fem_eccentricity=0.4")
    wait_readout(page, 2)
    page.get_by_text("Finite elements", exact=True).click()
    page.locator(".md-fem-run button").click()
    page.locator(".md-fem-split").wait_for(timeout=120_000)
    fields = page.locator(".md-fem-fields")
    fields.locator("canvas").first.wait_for(timeout=60_000)
    page.wait_for_timeout(500)
    assert fields.locator(".bk-Canvas, .bk-canvas, canvas").count() >= 2
    assert "the pair's members" in page.locator(".md-fem-fields-caption div").first.inner_text()
    shot(page, "app-fem-pair", page.locator(".md-fem").first)


def test_the_page_needs_no_network(server, page):
    """A lecture hall without a network: no request leaves the server (no web font, no CDN
    stylesheet), on the first page and in every tab.  Nor does the page load BokehJS bundles it
    never uses (WebGL, MathJax: ``skip_webgl``, ``skip_mathjax``), and no script fails without them."""
    outside: list[str] = []
    scripts: list[str] = []
    errors: list[str] = []

    def route(r):
        if r.request.resource_type == "script":
            scripts.append(r.request.url)
        if r.request.url.startswith(server):
            r.continue_()
        else:
            outside.append(r.request.url)
            r.abort()

    page.on("pageerror", lambda e: errors.append(str(e)))
    page.route("**/*", route)
    page.goto(server)
    wait_readout(page, 2)
    wait_field(page)
    open_every_tab(page, 700)
    assert outside == []
    assert any("bokeh.min.js" in u for u in scripts), scripts
    assert not [u for u in scripts if "bokeh-gl" in u or "mathjax" in u], scripts
    webgl = page.evaluate("""() => Bokeh.documents.flatMap(
        (doc) => [...doc.all_models].filter((m) => m.output_backend === 'webgl').map((m) => m.type))""")
    assert webgl == [] and errors == [], (webgl, errors)
    font = page.evaluate("getComputedStyle(document.body).fontFamily")
    assert font.rstrip().endswith("sans-serif")     # local fonts, with a generic fallback last


def test_labels_click_keys_step_and_symbols_are_explained(server, page):
    """A checkbox's words toggle it; every slider steps with the arrow keys; a '?' per card says
    what each symbol means."""
    page.goto(server)
    wait_readout(page, 2)
    page.get_by_text("overlay the other cases", exact=True).click()
    deadline = time.time() + 30
    while time.time() < deadline and "overlay=1" not in page.url:
        page.wait_for_timeout(200)
    assert "overlay=1" in page.url
    for attr, before, after in (("a1_um", "5.00 µm", "5.10 µm"), ("poisson1", "0.40", "0.41"),
                                ("log_E1", "2.00 MPa", "2.09 MPa")):
        title = page.locator(f".md-slider-{attr} .bk-slider-title").first
        assert before in title.inner_text()
        page.locator(f".md-slider-{attr} .noUi-handle").first.press("ArrowRight")
        page.wait_for_timeout(300)
        assert after in title.inner_text(), (attr, title.inner_text())
    page.locator(".md-symbols").first.hover()
    page.get_by_text("the radius of the hole inside the ring", exact=False).first.wait_for(timeout=5000)
    shot(page, "app-symbols")


def test_presentation_and_dark_switches(server, page):
    """A projector at 1024x768: ?present=1 folds the sidebar and puts the spectrum beside the
    view with larger fonts; ?theme=dark darkens the page; the header's switches toggle each (the
    rest of the URL kept) and the page is the one built for that URL, not a cached default."""
    page.set_viewport_size({"width": 1024, "height": 768})
    page.goto(server + "?present=1&theme=dark&n=3")
    wait_readout(page, 3)
    wait_field(page)
    assert page.locator("#sidebar.hidden").count() == 1
    field = page.locator(".md-field canvas").first.bounding_box()
    assert field["y"] + field["height"] <= 768 and field["x"] + field["width"] <= 1024   # no scrolling
    bg = page.evaluate("getComputedStyle(document.body).backgroundColor")
    assert sum(int(v) for v in re.findall(r"\d+", bg)[:3]) < 3 * 80, bg     # dark
    shot(page, "app-presentation-dark")
    page.locator("button.md-switch-present").click()
    page.wait_for_url(re.compile(r"^(?!.*present=1).*theme=dark.*$"), timeout=20_000)
    wait_readout(page, 3)
    assert page.locator("#sidebar.hidden").count() == 0 and "n=3" in page.url
    page.set_viewport_size({"width": 1500, "height": 1100})


def test_a_page_opened_on_each_tab_builds_without_a_server_error(server, page):
    """Every ``?tab=`` as the page's first view: the tab is the open one and shows its content, and
    the server logs no error (a page opened on the FE tab once failed in the server while clicking
    to it worked).  Then plain GETs (no browser) of the layouts a URL can ask for."""
    from app.state import TABS
    from app.views.extras import TAB_TITLES

    log = LOGS / f"server-{urllib.parse.urlsplit(server).port}.log"
    start = log.stat().st_size
    for tab in TABS:
        page.goto(f"{server}?tab={tab}")
        wait_readout(page, 2)
        active = page.locator(".bk-tab.bk-active")
        active.first.wait_for(timeout=30_000)
        assert active.first.inner_text().strip() == TAB_TITLES[tab], tab
    for query in ("?tab=fem&present=1", "?tab=map&theme=dark", "?tab=sweep&present=1&theme=dark"):
        with urllib.request.urlopen(server + query, timeout=60) as r:
            assert r.status == 200 and b"microdisk" in r.read(), query
    page.wait_for_timeout(1000)
    text = log.read_text()[start:]
    assert not re.search(r"Traceback|update failed|ERROR|Exception", text), text[-3000:]
