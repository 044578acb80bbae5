"""The web leaderboard (``index.html``): self-contained, columns generic over the ranking
entries, and rendered by a real headless Chromium (rows equal the JSON, a click on a column head
sorts, no console errors, a screenshot beside the page)."""

import json
import re
import shutil
from pathlib import Path

import pytest

from maglev_gym.benchmark import webpage
from maglev_gym.benchmark.leaderboard import load_suite, run_leaderboard

DRIVER = Path("/usr/bin/chromedriver")
QUICK = ("--only", "--agent", "toy_agents:PID", "--agent", "toy_agents:Measured", "--agent",
         "toy_agents:Falls", "--seeds", "0-1", "--steps", "60", "--workers", "1",
         "--scenarios", "paper-steady,paper-harmonic,nonlinear-step",
         "--robustness", "robust-noise-delay", "--curve", "sweep-harmonic-1hz,sweep-harmonic-5hz")


def embedded(page: str) -> dict:
    return json.loads(page.split('type="application/json">')[1].split("</script>")[0])


@pytest.fixture(scope="module")
def board(tmp_path_factory):
    from maglev_gym.cli.main import main

    stress = tmp_path_factory.mktemp("stress")
    config = stress / "stress.yaml"
    config.write_text("seeds: [0]\nsteps: 300\naxes:\n"
                      "  sensor_delay: {range: [0, 4], grid_points: 3, resolution: 1}\n"
                      "  gap_noise: {range: [0, 100], grid_points: 2, resolution: 50}\n")
    assert main(["stress", "--config", str(config), "--only", "--agent", "toy_agents:PID",
                 "--agent", "toy_agents:Measured", "--workers", "1", "--out", str(stress)]) == 0
    out = tmp_path_factory.mktemp("board")
    assert main(["leaderboard", "--out", str(out), "--stress", str(stress / "stress.json"),
                 *QUICK]) == 0
    return out


def test_the_page_is_self_contained_and_holds_the_ranking(board):
    page = (board / "index.html").read_text()
    # nothing fetched: no external script, style, image or link (the SVG namespace is a name)
    assert not re.findall(r"""(?:src|href)\s*=\s*["'](?!data:|#)""", page)
    assert not re.findall(r"https?://(?!www\.w3\.org/2000/svg)", page)
    assert "<link rel=\"stylesheet\"" not in page and "fetch(" not in page and "import(" not in page
    data = embedded(page)
    ranking = json.loads((board / "leaderboard.json").read_text())
    main = data["tables"]["main"]
    assert [r["agent"] for r in main["rows"]] == [e["agent"] for e in ranking["entries"]]
    assert [r["score"]["mean"] for r in main["rows"]] == [e["score"]["mean"] for e in ranking["entries"]]
    assert [r["agent"] for r in data["tables"]["robustness"]["rows"]] == \
        [e["agent"] for e in ranking["robustness_entries"]]
    keys = [c["key"] for c in main["columns"]]
    assert keys[:3] == ["rank", "agent", "information"]
    assert {"score", "tie_break", "metrics.rms_current_a", "compute_us.p99", "failures"} <= set(keys)
    assert page.count("<svg") >= 3  # the rejection curve and the two paper scenarios' traces
    assert "gap on paper-steady" in page and "gap on paper-harmonic" in page
    assert {p["agent"] for p in data["provenance"]} == {"toy_agents:PID", "toy_agents:Measured",
                                                        "toy_agents:Falls"}
    assert all(p["agent_hash"].startswith("sha256:") for p in data["provenance"])


def test_a_bad_stress_report_is_one_line(tmp_path, capsys):
    from maglev_gym.cli.main import main

    bad = tmp_path / "stress.json"
    bad.write_text('{"axes": []}')
    assert main(["leaderboard", "--out", str(tmp_path / "out"), "--stress", str(bad), *QUICK]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a maglev-bench stress report" in err
    assert not (tmp_path / "out").exists()


def test_extra_ranking_columns_appear_without_code_changes(tmp_path):
    result = run_leaderboard(load_suite(), agents=["toy_agents:PID"], only=True, seeds=[0, 1],
                             scenarios=["paper-steady"], robustness=[], curve=[], steps=40,
                             workers=1)
    for e in result.entries:
        e["iqm"] = {"mean": 0.5, "ci95": 0.1, "low": 0.4, "high": 0.6}
        e["tied_with_next"] = True
    table = webpage.page_data(result)["tables"]["main"]
    kinds = {c["key"]: c["kind"] for c in table["columns"]}
    assert kinds["iqm"] == "ci" and kinds["tied_with_next"] == "bool" and kinds["agent"] == "text"
    assert table["rows"][0]["iqm"] == {"mean": 0.5, "ci95": 0.1}


def _browser(tmp_path):
    if not (shutil.which("chromium") and DRIVER.is_file()):
        pytest.skip("Chromium is not installed (apt-get install -y chromium chromium-driver)")
    webdriver = pytest.importorskip("selenium.webdriver")
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    for flag in (*webpage.CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile'}",
                 "--window-size=1400,2400"):
        options.add_argument(flag)
    options.binary_location = shutil.which("chromium")
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(str(DRIVER)), options=options)


def _column(driver, table: str, key: str) -> list[str]:
    from selenium.webdriver.common.by import By

    cells = driver.find_elements(By.CSS_SELECTOR, f'table[data-table="{table}"] tbody td[data-key="{key}"]')
    return [c.get_attribute("data-sort") for c in cells]


def _click(driver, table: str, key: str) -> None:
    from selenium.webdriver.common.by import By

    driver.find_element(By.CSS_SELECTOR, f'table[data-table="{table}"] th[data-key="{key}"]').click()


def test_the_page_renders_in_headless_chromium(board, tmp_path):
    driver = _browser(tmp_path)
    try:
        from selenium.webdriver.common.by import By
        from selenium.webdriver.support.ui import WebDriverWait

        driver.get((board / "index.html").as_uri())
        WebDriverWait(driver, 30).until(
            lambda d: d.find_element(By.TAG_NAME, "body").get_attribute("data-ready") == "1")
        data = embedded((board / "index.html").read_text())
        ranking = json.loads((board / "leaderboard.json").read_text())["entries"]

        # the rendered rows are the JSON's, in rank order, with every column
        rows = driver.find_elements(By.CSS_SELECTOR, 'table[data-table="main"] tbody tr')
        assert len(rows) == len(ranking) == 3
        assert _column(driver, "main", "agent") == [e["agent"] for e in ranking]
        assert [float(v) for v in _column(driver, "main", "score")] == [e["score"]["mean"] for e in ranking]
        assert [float(v) for v in _column(driver, "main", "rank")] == [1, 2, 3]
        heads = driver.find_elements(By.CSS_SELECTOR, 'table[data-table="main"] thead th')
        assert [h.get_attribute("data-key") for h in heads] == \
            [c["key"] for c in data["tables"]["main"]["columns"]]
        first = rows[0].find_elements(By.TAG_NAME, "td")
        assert first[1].text == ranking[0]["agent"]
        assert first[2].text == ranking[0]["information"]  # the tier badge
        assert rows[0].find_elements(By.CSS_SELECTOR, "svg.bar")  # CI bars

        # a click on a column head sorts by it; a second click reverses
        _click(driver, "main", "agent")
        assert _column(driver, "main", "agent") == sorted(e["agent"] for e in ranking)
        _click(driver, "main", "agent")
        assert _column(driver, "main", "agent") == sorted((e["agent"] for e in ranking), reverse=True)
        _click(driver, "main", "metrics.rms_current_a")
        currents = [float(v) for v in _column(driver, "main", "metrics.rms_current_a")]
        assert currents == sorted(e["metrics"]["rms_current_a"]["mean"] for e in ranking)
        assert currents != [e["metrics"]["rms_current_a"]["mean"] for e in ranking] or \
            _column(driver, "main", "agent") != [e["agent"] for e in ranking]
        _click(driver, "main", "rank")
        assert _column(driver, "main", "agent") == [e["agent"] for e in ranking]
        assert len(driver.find_elements(By.CSS_SELECTOR, 'table[data-table="robustness"] tbody tr')) == 3
        assert driver.find_elements(By.CSS_SELECTOR, "svg.chart polyline")

        # the stress report's breaking points, sortable by their margin
        stress = data["tables"]["stress"]
        assert _column(driver, "stress", "agent") == [r["agent"] for r in stress["rows"]] \
            == ["toy_agents:PID", "toy_agents:Measured"]
        cells = driver.find_elements(
            By.CSS_SELECTOR, 'table[data-table="stress"] tbody td[data-key="gap_noise"]')
        assert [c.text for c in cells] == [r["gap_noise"]["text"] for r in stress["rows"]]
        assert all(" um" in c.text for c in cells)
        _click(driver, "stress", "sensor_delay")
        margins = [float(v) for v in _column(driver, "stress", "sensor_delay")]
        assert margins == sorted(r["sensor_delay"]["sort"] for r in stress["rows"])

        driver.save_screenshot(str(board / "screenshot.png"))
        errors = [e for e in driver.get_log("browser") if e["level"] in ("SEVERE", "ERROR")]
        assert errors == []
    finally:
        driver.quit()
    assert (board / "screenshot.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_leaderboard_screenshot_option_writes_the_png(board, tmp_path, cli):
    if not shutil.which("chromium"):
        pytest.skip("Chromium is not installed (apt-get install -y chromium chromium-driver)")
    out = tmp_path / "board"
    shutil.copytree(board / "entries", out / "entries")  # reused: no episode runs
    r = cli("leaderboard", "--out", str(out), *QUICK, "--screenshot")
    assert r.returncode == 0, r.stderr
    assert "re-run" not in r.stdout
    png = (out / "screenshot.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
    r = cli("leaderboard", "--out", str(out), *QUICK)  # a page without a new screenshot: removed
    assert r.returncode == 0 and not (out / "screenshot.png").exists()
