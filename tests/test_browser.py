"""report.html and the viser page in a real browser (headless Chromium): they render, run their
scripts without errors and show what they should. Skipped where Chromium cannot be had
(tools/ci_install_chromium.sh installs Debian's package)."""

import shutil
from pathlib import Path

import pytest
from cdp import Chromium, find_chromium, free_port

from chembt.report import load_run, write_report

RECORD = Path(__file__).parent / "data" / "nacl_record"

pytestmark = pytest.mark.skipif(
    find_chromium() is None,
    reason="no chromium on PATH: install Debian's package (tools/ci_install_chromium.sh: apt-get install -y chromium)",
)


@pytest.fixture
def browser():
    try:
        with Chromium(1280, 900) as chromium:
            yield chromium
    except RuntimeError as exc:  # installed but cannot start here (no display libraries, a broken profile)
        pytest.skip(f"chromium cannot start on this machine: {exc}")


def test_the_report_page_renders_with_no_script_errors(tmp_path, browser):
    run = tmp_path / "run"
    shutil.copytree(RECORD, run)
    page = browser.open(write_report(run).resolve().as_uri())
    assert page.wait_for("document.body && document.body.getAttribute('data-ready') === '1'", timeout=30)
    assert page.errors == []
    counts = page.evaluate("""({
        badge: document.querySelector('#outcome .badge').textContent,
        nodes: document.querySelectorAll('#tree li').length,
        bars: document.querySelectorAll('#timeline rect.bar').length,
        plots: Array.from(document.querySelectorAll('#plots figure')).map(f => f.getAttribute('data-plot')),
        plotWidth: document.querySelector('#plots svg').getBoundingClientRect().width,
        steps: document.querySelectorAll('#steps tr').length - 1,
    })""")
    nodes = len(load_run(run).tree["nodes"])
    assert counts["badge"] == "done" and counts["nodes"] == nodes and counts["bars"] > 20 and counts["steps"] == 8
    assert counts["plots"] == ["pour curves", "turbidity", "temperature"] and counts["plotWidth"] > 200
    found = page.evaluate("""(() => {  // a bar clicked finds its node in the tree, opening its branch
        const bar = document.querySelectorAll('#timeline rect.bar')[10];
        bar.dispatchEvent(new MouseEvent('click', {bubbles: true}));
        const hl = document.querySelector('#tree .hl');
        return hl && hl.id === 'node-' + bar.getAttribute('data-node') && hl.offsetParent !== null;
    })()""")
    assert found
    page.evaluate(
        "document.getElementById('filter').value = 'pour'; document.getElementById('filter').dispatchEvent(new Event('input'))"
    )
    shown = page.evaluate(
        "Array.from(document.querySelectorAll('#tree li')).filter(li => li.style.display !== 'none').length"
    )
    assert 0 < shown < nodes
    page.screenshot(str(tmp_path / "report.png"))
    assert (tmp_path / "report.png").stat().st_size > 10_000
    assert page.errors == []


def test_the_viser_page_renders_the_replay_with_no_script_errors(tmp_path, browser):
    pytest.importorskip("viser")
    from chembt.view.server import ReplayView

    view = ReplayView(RECORD, port=free_port(), at=200.0)
    try:
        page = browser.open(view.url)
        assert page.wait_for(
            "document.querySelector('canvas') !== null && document.body.innerText.includes('t = 200.0 s')", timeout=60
        )
        text = page.evaluate("document.body.innerText")
        assert "chembt view" in text and "time (s)" in text and "skill:" in text and "camera: last image" in text
        sizes = page.evaluate("Array.from(document.querySelectorAll('canvas')).map(c => [c.width, c.height])")
        assert max(w * h for w, h in sizes) > 600 * 400  # the 3-D scene's canvas fills the window
        view.slider.value = 60.0  # the server moves the slider: the page follows
        assert page.wait_for("document.body.innerText.includes('t = 60.0 s')", timeout=30)
        page.screenshot(str(tmp_path / "viser.png"))
        assert (tmp_path / "viser.png").stat().st_size > 10_000
        assert page.errors == []
    finally:
        view.stop()
