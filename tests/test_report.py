import json
import os
import shutil
import subprocess
import tempfile

import pytest

from swim.eval.report import write_report
from swim.eval.summary import terminal_summary
from swim.stats import sign_test, success_summary, wilson_interval


def test_wilson_interval_known_values():
    lo, hi = wilson_interval(20, 25)
    assert lo == pytest.approx(0.609, abs=1e-3) and hi == pytest.approx(0.911, abs=1e-3)
    assert wilson_interval(0, 25)[0] == 0.0 and wilson_interval(25, 25)[1] == 1.0
    with pytest.raises(ValueError, match="trials"):
        wilson_interval(0, 0)


def test_sign_test_known_values():
    assert sign_test(0, 0) == 1.0 and sign_test(3, 3) == 1.0
    assert sign_test(5, 0) == pytest.approx(2 / 32) and sign_test(0, 5) == sign_test(5, 0)
    assert sign_test(52, 37) == pytest.approx(0.137, abs=0.002)  # medium's round 1 against round 0
    with pytest.raises(ValueError, match="counts"):
        sign_test(-1, 2)


def test_wilson_interval_holds_the_rate_despite_rounding():
    # before the clamp, 105 of these (e.g. 4 of 4, 0 of 75) had a bound a hair past the rate: negative error bars
    for n in range(1, 301):
        for k in range(n + 1):
            lo, hi = wilson_interval(k, n)
            assert 0.0 <= lo <= k / n <= hi <= 1.0, (k, n)


def _results():
    tasks = {t: {"robot": "franka", **success_summary([True, False, True, True]), "plan_seconds_median": 0.4} for t in ("cabinet", "knife")}
    continual = [{"round": 0, "success_rate": 0.5, "per_task": {"cabinet": 0.5, "knife": 0.5}, "practice": {"success_rate": 0.6}},
                 {"round": 1, "success_rate": 0.75, "per_task": {"cabinet": 0.75, "knife": 0.75}}]
    return {"tasks": tasks, "continual": continual, "settings": {"preset": "debug"}, "seeds": {"run": 0}, "timings": {"deploy": 1.0}}


def test_report_files(tmp_path):
    page = write_report(tmp_path / "rep", _results())
    assert json.loads((tmp_path / "rep" / "results.json").read_text())["tasks"]["knife"]["successes"] == 3
    text = page.read_text()
    assert "cabinet" in text and "continual.png" in text and "success_per_task.png" in text
    with pytest.raises(ValueError, match="empty"):
        write_report(tmp_path / "rep2", {"tasks": {}})
    one = {**_results(), "continual": _results()["continual"][:1]}  # a run without continual rounds (quick)
    assert "continual.png" not in write_report(tmp_path / "rep3", one).read_text()
    assert not (tmp_path / "rep3" / "continual.png").exists()


def test_terminal_summary_tabulates_every_agent_and_flags_privileged_crops():
    res = {**_results(), "baselines": {"bc_affordance": {t: {**success_summary([False, False, True, False])} for t in ("cabinet", "knife")}},
           "stand_ins": {"region": {"what": "the simulator's segmentation", "privileged": True}}}
    res["continual"][1]["paired"] = {"cabinet": {"gained": 2, "lost": 1}, "knife": {"gained": 1, "lost": 0}}
    text = terminal_summary(res, "r/index.html")
    lines = text.splitlines()
    header = next(line for line in lines if line.startswith("task"))
    assert header.split() == ["task", "swim", "bc_affordance"]
    cabinet = next(line for line in lines if line.startswith("cabinet"))
    lo, hi = res["tasks"]["cabinet"]["ci95"]
    assert f"0.75 ({lo:.2f}-{hi:.2f})" in cabinet and "0.25" in cabinet
    assert next(line for line in lines if line.startswith("mean")).split() == ["mean", "0.75", "0.25"]
    assert "round 1 0.75 (+3 -1)" in text and "PRIVILEGED" in text and lines[-1] == "report: r/index.html"
    assert [line.split()[0] for line in lines if line.startswith(("cabinet", "knife"))] == ["cabinet", "knife"]
    res["settings"] = {"tasks": ["knife", "cabinet"]}  # the run's order, not the file's sorted keys
    assert [line.split()[0] for line in terminal_summary(res, "r").splitlines() if line.startswith(("cabinet", "knife"))] \
        == ["knife", "cabinet"]
    # pooled over seeds: the per-seed means and the sign test's p
    res["mean_per_seed"] = {"swim": [0.5, 1.0], "bc_affordance": [0.25, 0.25]}
    res["continual"][1]["paired"] = {"gained": 3, "lost": 1, "sign_test_p": 0.625}
    text = terminal_summary(res, "r/index.html")
    assert "0.75 (seeds 0.50, 1.00)" in text and "(+3 -1, p = 0.62)" in text and "blow-ups" not in text
    res["tasks"]["knife"]["unstable"], res["collection"] = 1, {"knife": {"unstable": 2}}
    assert "simulator blow-ups (episodes ended and marked, failures in trials, left out of training): swim 1, collection 2" \
        in terminal_summary(res, "r/index.html")


def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")


def test_report_renders_in_headless_browser(tmp_path):
    browser = _chromium()
    if browser is None:
        if os.environ.get("CI"):
            pytest.fail("CI must have chromium (apt-get install chromium): the report is checked in a real browser")
        pytest.skip("no chromium on this machine (apt-get install chromium)")
    page = write_report(tmp_path / "rep", _results())
    args = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
            "--disable-background-networking", "--disable-component-update", "--disable-sync",
            f"--user-data-dir={tempfile.mkdtemp()}", "--virtual-time-budget=5000", "--dump-dom", page.as_uri()]
    dom = subprocess.run(args, capture_output=True, text=True, timeout=120).stdout
    # the page's own script counts the images that decoded; every plot must have loaded
    assert 'data-images-loaded="2/2"' in dom, dom[:500]
    assert "<td>knife</td>" in dom
