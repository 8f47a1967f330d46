import pytest

from swim.eval.stages import StageCache, StageError


def test_finished_stages_are_skipped_and_a_crash_resumes(tmp_path):
    calls = []

    def ok(folder):
        calls.append("ok")
        (folder / "out.txt").write_text("x")
        return {"n": 1}

    def crash(folder):
        calls.append("crash")
        raise RuntimeError("boom")

    cache = StageCache(tmp_path, log=lambda m: None)
    assert cache.run("a", {"k": 1}, ok) == {"n": 1}
    with pytest.raises(RuntimeError, match="boom"):
        cache.run("b", {"k": 1}, crash)
    assert cache.done("b") is None  # a failed stage is not marked finished
    cache2 = StageCache(tmp_path, log=lambda m: None)
    assert cache2.run("a", {"k": 1}, ok) == {"n": 1}
    assert cache2.run("b", {"k": 1}, ok) == {"n": 1}
    assert calls == ["ok", "crash", "ok"]
    with pytest.raises(StageError, match="k: 1 -> 2"):
        cache2.run("a", {"k": 2}, ok)


def test_settings_added_later_match_at_their_default(tmp_path):
    """A stage recorded before a config field existed is reused when the field holds its default, and refused
    (naming the setting) when it does not."""
    import json

    from swim.planning.config import PlanningConfig

    cache = StageCache(tmp_path, log=lambda m: None)
    calls = []
    cache.run("plan", {"cfg": PlanningConfig(), "n": 1}, lambda f: calls.append(1) or {"ok": 1})
    marker = tmp_path / "plan" / "stage.json"
    stored = json.loads(marker.read_text())
    del stored["key"]["cfg"]["anchor_fraction"]  # as written by a swim before the field was added
    marker.write_text(json.dumps(stored))
    assert cache.run("plan", {"cfg": PlanningConfig(), "n": 1}, lambda f: calls.append(2)) == {"ok": 1}
    assert calls == [1]
    with pytest.raises(StageError, match="other settings"):
        cache.run("plan", {"cfg": PlanningConfig(anchor_fraction=0.5), "n": 1}, lambda f: None)
    with pytest.raises(StageError, match="other settings"):
        cache.run("plan", {"cfg": PlanningConfig(), "n": 2}, lambda f: None)


def test_settings_added_later_match_what_they_meant_before(tmp_path):
    """A field with a LEGACY value (what the code did before the field existed) matches only that value: a stage
    whose GMM fitted all of R_D is not reused where it now fits the exploration episodes only."""
    import json

    from swim.agents.swim_agent import AgentConfig

    cache = StageCache(tmp_path, log=lambda m: None)
    cache.run("deploy", {"agent": AgentConfig(gmm_data="all")}, lambda f: {"ok": 1})
    marker = tmp_path / "deploy" / "stage.json"
    stored = json.loads(marker.read_text())
    del stored["key"]["agent"]["gmm_data"]  # as written by a swim before the field was added
    marker.write_text(json.dumps(stored))
    assert cache.run("deploy", {"agent": AgentConfig(gmm_data="all")}, lambda f: None) == {"ok": 1}
    with pytest.raises(StageError, match="other settings"):
        cache.run("deploy", {"agent": AgentConfig()}, lambda f: None)


def test_a_finished_stage_whose_file_changed_is_recomputed_in_one_line(tmp_path, capsys):
    calls, logs = [], []

    def ok(folder):
        calls.append("ok")
        (folder / "out.bin").write_bytes(bytes(range(256)))
        return {"n": 1}

    StageCache(tmp_path, log=lambda m: None).run("a", {"k": 1}, ok)
    data = bytearray((tmp_path / "a" / "out.bin").read_bytes())
    data[100] ^= 0xFF
    (tmp_path / "a" / "out.bin").write_bytes(bytes(data))
    assert StageCache(tmp_path, log=logs.append).run("a", {"k": 1}, ok) == {"n": 1}
    assert calls == ["ok", "ok"]
    line = next(m for m in logs if "recomputing" in m)
    assert "out.bin" in line and "sha256" in line and "\n" not in line
    # a stage from before manifests is kept, with one note
    (tmp_path / "a" / "manifest.json").unlink()
    assert StageCache(tmp_path, log=lambda m: None).run("a", {"k": 1}, ok) == {"n": 1} and calls == ["ok", "ok"]
    assert "no manifest.json" in capsys.readouterr().err


def test_a_stage_that_other_code_made_is_kept_and_named(tmp_path, monkeypatch):
    import json

    from swim.code import code_fingerprint
    from swim.eval import stages

    lines = []
    cache = StageCache(tmp_path, log=lines.append)
    cache.run("a", {"k": 1}, lambda folder: {"n": 1})
    assert json.loads((tmp_path / "a" / "stage.json").read_text())["code"] == code_fingerprint()
    again = StageCache(tmp_path, log=lines.append)
    again.run("a", {"k": 1}, lambda folder: {"n": 2})
    assert again.other_code == {} and not any("other code" in line for line in lines)
    monkeypatch.setattr(stages, "code_fingerprint", lambda: "0123456789ab")  # the code changed since
    later = StageCache(tmp_path, log=lines.append)
    assert later.run("a", {"k": 1}, lambda folder: {"n": 3}) == {"n": 1}  # kept, not redone
    assert later.other_code == {"a": code_fingerprint()}
    assert f"made by other code ({code_fingerprint()}, this is 0123456789ab)" in lines[-1] and str(tmp_path / "a") in lines[-1]


def test_the_code_fingerprint_follows_the_source(tmp_path):
    from swim.code import fingerprint_of

    def tree(name, files):
        for rel, text in files.items():
            (tmp_path / name / rel).parent.mkdir(parents=True, exist_ok=True)
            (tmp_path / name / rel).write_text(text)
        return fingerprint_of(tmp_path / name)

    base = {"a.py": "x = 1\n", "sub/b.py": "y = 2\n", "notes.txt": "not code"}
    fp = tree("one", base)
    assert len(fp) == 12 and tree("two", base) == fp  # the same source elsewhere
    assert tree("three", {**base, "notes.txt": "changed"}) == fp  # only .py files count
    assert tree("four", {**base, "a.py": "x = 2\n"}) != fp
    assert tree("five", {"c.py": "x = 1\n", "sub/b.py": "y = 2\n"}) != fp  # a file renamed
