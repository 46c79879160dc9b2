"""The study page of a finished study in headless Chromium: its plots load and its table is there.

Needs Debian's `chromium`; skipped only outside CI (CI=true makes a missing browser an error).
"""

import os
import re
import shutil
import subprocess

import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
if CHROMIUM is None and not os.environ.get("CI"):
    pytest.skip("chromium is not installed (apt-get install chromium)", allow_module_level=True)

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-dev-shm-usage", "--hide-scrollbars"]


def chromium(tmp_path, *args: str) -> subprocess.CompletedProcess:
    assert CHROMIUM, "chromium is required in CI: apt-get install chromium"
    profile = tmp_path / "profile"
    profile.mkdir(exist_ok=True)
    return subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={profile}", *args],
                          capture_output=True, text=True, timeout=90)


def test_study_page_renders_plots_and_table(server, compression_study, tmp_path):
    url = f"{server.url}/ui/studies/{compression_study}"
    dom = chromium(tmp_path, "--virtual-time-budget=5000", "--dump-dom", url)
    assert dom.returncode == 0, dom.stderr[-2000:]
    html = dom.stdout
    for plot in ("curves", "metrics"):  # onload stamps data-loaded with the decoded image's width
        tag = re.search(rf'<img[^>]*id="{plot}"[^>]*>', html)
        assert tag, f"no {plot} image"
        width = re.search(r'data-loaded="(\d+)"', tag.group(0))
        assert width and int(width.group(1)) > 100, f"{plot} image did not load: {tag.group(0)}"
    table = html.split('id="results"', 1)[1].split("</table>", 1)[0]
    assert len(re.findall(r"<tr>", table)) == 1 + 2  # header + two cases
    assert "modulus_Pa" in table and "cor [-]" in table and 'class="status done"' in table

    shot = tmp_path / "study.png"
    r = chromium(tmp_path, "--window-size=1280,1500", f"--screenshot={shot}", url)
    assert r.returncode == 0 and shot.stat().st_size > 20_000
    keep = os.environ.get("GELSWEEP_SCREENSHOT")
    if keep:
        shutil.copy(shot, keep)


def test_front_page_shows_the_demo_button_and_the_study(server, compression_study, tmp_path):
    dom = chromium(tmp_path, "--dump-dom", server.url + "/")
    assert dom.returncode == 0
    assert 'id="start-demo"' in dom.stdout and compression_study in dom.stdout
