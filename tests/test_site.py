"""Claims about the course site (``bash scripts/docs.sh``), checked in a real browser.

The site is built the way an instructor builds it, by the script, here in fast mode
(``CONTRACTIVE_MPC_FAST=1``: the lessons' closed loops shortened) into a temporary folder, served from
127.0.0.1 (Sphinx's search reads its index over HTTP) and opened in Debian's headless Chromium through
selenium. ``scripts/install_chromium.sh`` installs ``chromium`` and ``chromium-driver`` when they are
missing (CI runs as root with the package registries reachable).

Claims: the build succeeds with no warning (``-W -n``: every cross-reference resolves, no lesson cell
raises); every relative link and image of every page points at a file of the site, and every
``#fragment`` at an id of its page; the home page, the ten lesson pages, the API page and the guides load
with no browser console error and nothing requested from another host, every image loaded
(``naturalWidth > 0``), every equation typeset by MathJax (each ``.math`` element holds MathJax output
and no TeX error); each lesson page holds a figure, the outputs of its executed cells, and links to its
notebook and its ``.py`` source; the lessons with sliders say that they need a kernel; the API page has
every public name of the README; the site's search finds ``PlainNMPC``.
"""

from __future__ import annotations

import functools
import html
import http.server
import os
import re
import subprocess
import tempfile
import threading
import time
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest

pytestmark = pytest.mark.site

REPO = Path(__file__).resolve().parents[1]
LESSONS = sorted(p.stem for p in (REPO / "lessons").glob("[0-9][0-9]_*.ipynb"))
WIDGET_LESSONS = {"05_comparison", "07_outer_tube"}
GUIDES = ["docs/design.html", "docs/instructor.html", "lessons/README.html", "figures/README.html",
          "benchmarks/README.html"]
#: The public names of the README's "API at a glance" and their documented paths on the API page.
README_API = [
    "contractive_mpc.PlainNMPC", "contractive_mpc.ContractiveNMPC", "contractive_mpc.TubeRobustNMPC",
    "contractive_mpc.IteratedRobustNMPC", "contractive_mpc.iterate", "contractive_mpc.simulation.simulate",
    "contractive_mpc.simulation.SimulationResult", "contractive_mpc.compare.compare",
    "contractive_mpc.compare.Comparison", "contractive_mpc.scenarios.climb_forward_land",
    "contractive_mpc.scenarios.spiral_descent", "contractive_mpc.scenarios.spiral_descent_gusts",
    "contractive_mpc.scenarios.Scenario", "contractive_mpc.DiscreteModel", "contractive_mpc.Quadcopter",
    "contractive_mpc.Pendulum", "contractive_mpc.Model", "contractive_mpc.baselines.IpoptNMPC",
    "contractive_mpc.baselines.CannonTubeNMPC", "contractive_mpc.errors.InvalidInputError",
    "contractive_mpc.errors.ContractiveMPCError", "contractive_mpc.algorithms.Prediction",
]
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--window-size=1280,900"]
BUILD_TIMEOUT = 3600  # s; the fast-mode build takes 2-6 min (CPU about 2 min)
KERNEL_LOG = "Kernel is running over TCP without encryption"
#: The html folder of a site this fixture built before (its path is in the failure's temp folder):
#: set, the checks run on it without a new build.
PREBUILT = "CONTRACTIVE_MPC_SITE"


def _page_text(path: Path) -> str:
    """What a page says, tags dropped (a highlighted code block is split into spans)."""
    return html.unescape(re.sub(r"<[^>]+>", "", path.read_text(encoding="utf-8")))


@pytest.fixture(scope="module")
def site() -> Path:
    if os.environ.get(PREBUILT):
        return Path(os.environ[PREBUILT])  # re-running the checks on a site already built by this fixture
    out = Path(tempfile.mkdtemp(prefix="site-"))
    env = {**os.environ, "CONTRACTIVE_MPC_FAST": "1", "DOCS_BUILD_DIR": str(out)}
    # .venv set up first (a no-op when current), so what pip prints is not taken for the build's output
    setup = subprocess.run(["bash", "-c", "set -euo pipefail; source scripts/setup_venv.sh"], cwd=REPO,
                           capture_output=True, text=True)
    assert setup.returncode == 0, setup.stdout + setup.stderr
    run = subprocess.run(["bash", str(REPO / "scripts" / "docs.sh")], cwd=REPO, env=env, capture_output=True,
                         text=True, timeout=BUILD_TIMEOUT)
    assert run.returncode == 0, f"scripts/docs.sh failed:\n{run.stdout[-3000:]}\n{run.stderr[-6000:]}"
    warnings = [line for line in run.stderr.splitlines() if re.search(r"WARNING|ERROR|Traceback", line)]
    assert not warnings, "\n".join(warnings)
    assert KERNEL_LOG not in run.stderr
    return out / "html"


class _Links(HTMLParser):
    def __init__(self):
        super().__init__()
        self.targets, self.ids = [], set()

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if "id" in attrs:
            self.ids.add(attrs["id"])
        if tag == "a" and attrs.get("name"):
            self.ids.add(attrs["name"])
        for key in ("href", "src"):
            if attrs.get(key) and tag in ("a", "img", "link", "script"):
                self.targets.append(attrs[key])


@functools.cache
def _parse(path: Path) -> _Links:
    parser = _Links()
    parser.feed(path.read_text(encoding="utf-8"))
    return parser


def test_every_internal_link_resolves(site):
    pages = sorted(site.rglob("*.html"))
    pages = [p for p in pages if "_static" not in p.parts and "_modules" not in p.parts]
    assert len(pages) >= 20
    broken, checked = [], 0
    for page in pages:
        for target in _parse(page).targets:
            parts = urlsplit(target)
            if parts.scheme or parts.netloc:
                continue  # another host: not a link of the site (and never loaded: see the browser test)
            path = (page.parent / unquote(parts.path)).resolve() if parts.path else page
            if path.is_dir():
                path = path / "index.html"
            checked += 1
            if not path.is_file():
                broken.append(f"{page.relative_to(site)}: {target}")
            elif parts.fragment and path.suffix == ".html" and parts.fragment not in _parse(path).ids:
                broken.append(f"{page.relative_to(site)}: {target} (no such id)")
    assert checked > 500
    assert not broken, f"{len(broken)} broken internal links:\n" + "\n".join(broken[:50])


def test_lesson_pages_link_their_sources_and_say_what_needs_a_kernel(site):
    for lesson in LESSONS:
        page = site / "lessons" / f"{lesson}.html"
        raw, text = page.read_text(encoding="utf-8"), _page_text(page)
        downloads = [t for t in _parse(page).targets if "_downloads/" in t]
        assert any(t.endswith(f"/{lesson}.ipynb") for t in downloads), lesson
        assert any(t.endswith(f"/{lesson}.py") for t in downloads), lesson
        assert f"bash scripts/lab.sh lessons/{lesson}.ipynb" in text, lesson
        assert "executed when the site was built, in fast mode" in text, lesson
        assert ("need a running kernel" in text) == (lesson in WIDGET_LESSONS), lesson
        assert 'class="cell_output' in raw, f"{lesson}: no executed output on the page"


def test_api_page_has_every_public_name_of_the_readme(site):
    ids = _parse(site / "docs" / "api.html").ids
    missing = [name for name in README_API if name not in ids]
    assert not missing, missing
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    for name in ("PlainNMPC", "ContractiveNMPC", "TubeRobustNMPC", "IteratedRobustNMPC"):
        assert name in readme.split("## API at a glance")[1].split("\n## ")[0], f"README's API at a glance: {name}"


# --- in the browser ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def server(site):
    handler = functools.partial(_QuietHandler, directory=str(site))
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}"
    httpd.shutdown()
    httpd.server_close()


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format, *args):  # noqa: A002 - the base class's name
        pass


@pytest.fixture(scope="module")
def browser():
    install = subprocess.run(["bash", str(REPO / "scripts" / "install_chromium.sh")], capture_output=True, text=True)
    if install.returncode == 3:
        pytest.skip(install.stderr.strip())
    assert install.returncode == 0, install.stdout + install.stderr
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    for flag in CHROMIUM_FLAGS:
        options.add_argument(flag)
    profile = tempfile.mkdtemp(prefix="chromium-profile-")
    options.add_argument(f"--user-data-dir={profile}")
    options.binary_location = "/usr/bin/chromium"
    options.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    driver = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=options)
    driver.set_page_load_timeout(120)
    driver.set_script_timeout(120)
    yield driver
    driver.quit()


def _open(browser, url: str) -> dict:
    """Load a page, wait for MathJax to finish, and report what the page shows."""
    browser.get_log("browser")  # drop what an earlier page logged
    browser.get_log("performance")
    browser.get(url)
    browser.execute_async_script("""
        const done = arguments[arguments.length - 1];
        const wait = () => {
          if (document.readyState !== 'complete') return setTimeout(wait, 50);
          if (window.MathJax && MathJax.startup && MathJax.startup.promise) MathJax.startup.promise.then(() => done());
          else if (document.querySelector('.math')) setTimeout(wait, 100);
          else done();
        };
        wait();""")
    report = browser.execute_script("""
        const imgs = [...document.images];
        const math = [...document.querySelectorAll('.math')];
        return {
          url: location.href,
          images: imgs.length,
          broken_images: imgs.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.src.slice(0, 100)),
          figures: document.querySelectorAll('.cell_output img').length,
          math: math.length,
          untypeset: math.filter(m => !m.querySelector('mjx-container')).map(m => m.textContent.slice(0, 80)),
          tex_errors: document.querySelectorAll('mjx-merror').length,
        };""")
    report["console"] = [e["message"] for e in browser.get_log("browser") if e["level"] in ("SEVERE", "ERROR")]
    requests = []
    for entry in browser.get_log("performance"):
        message = entry["message"]
        if '"Network.requestWillBeSent"' in message:
            found = re.search(r'"url":"(https?://[^"]+)"', message)
            if found and not found.group(1).startswith("http://127.0.0.1"):
                requests.append(found.group(1))
    report["external_requests"] = requests
    return report


def _pages():
    return ["index.html", *(f"lessons/{lesson}.html" for lesson in LESSONS), "docs/api.html", *GUIDES]


def test_pages_load_clean_in_chromium(browser, server):
    reports = [_open(browser, f"{server}/{page}") for page in _pages()]
    home = reports[0]
    assert home["url"].endswith("/docs/index.html"), home["url"]  # the root's index.html points at the home page
    problems = []
    for page, r in zip(_pages(), reports, strict=True):
        for key in ("console", "broken_images", "untypeset", "external_requests"):
            if r[key]:
                problems.append(f"{page}: {key}: {r[key][:5]}")
        if r["tex_errors"]:
            problems.append(f"{page}: {r['tex_errors']} TeX errors")
        if page.startswith("lessons/0") or page.startswith("lessons/1"):
            if r["figures"] == 0:
                problems.append(f"{page}: no figure in the cells' outputs")
            if r["math"] == 0:
                problems.append(f"{page}: no equation")
    assert not problems, "\n".join(problems)
    lessons = [r for page, r in zip(_pages(), reports, strict=True) if re.match(r"lessons/\d\d_", page)]
    assert len(lessons) == 10 and all(r["figures"] > 0 and r["math"] > 0 for r in lessons)


def test_search_finds_plain_nmpc(browser, server):
    browser.get(f"{server}/search.html?q=PlainNMPC")
    deadline, results = time.monotonic() + 60, []
    while time.monotonic() < deadline:
        results = browser.execute_script(
            "return [...document.querySelectorAll('#search-results li a, ul.search li a')]"
            ".map(a => [a.getAttribute('href'), a.textContent])")
        if results:
            break
        time.sleep(0.5)
    assert results, "the search returned nothing for PlainNMPC"
    assert any("docs/api.html" in href and "PlainNMPC" in (href + text) for href, text in results), results[:10]
