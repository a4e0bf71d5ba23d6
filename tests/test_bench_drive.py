"""``bench segment`` / ``bench map`` smoke runs on the tiny drive: every figure printed, memory tracked."""
from __future__ import annotations

import json

from offroadlib.cli import main


def test_bench_segment_and_map(tiny_drive, tmp_path, capsys):
    man, run = tiny_drive
    for what, extra in (("segment", ["--exact-frames", "1", "--stride", "4"]), ("map", [])):
        out = tmp_path / f"{what}.json"
        assert main(["bench", what, "--model", str(run), "--manifest", str(man), "--frames", "24", "--warm", "8",
                     "--distill-steps", "5", "--work", str(tmp_path / "work"), "--out", str(out), *extra]) == 0
        text = capsys.readouterr().out
        r = json.loads(out.read_text())
        assert r["frames"] == 24 and r["peak_mb_after_warm"] > 0 and r["peak_growth"] >= 1.0
        assert "memory: peak" in text and "targets:" in text
        if what == "segment":
            assert r["fast_fps"] > 0 and r["exact_fps"] > 0 and "exact path" in text
        else:
            assert r["map_fps"] > 0 and r["votes"] > 0
    assert not list((tmp_path / "work").glob("bench-*"))   # scratch folders removed
