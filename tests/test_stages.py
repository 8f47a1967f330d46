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
