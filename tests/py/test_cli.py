import json

from conftest import run_primctl


def test_segment_writes_a_report_covering_the_file(tmp_path, cmu):
    report = tmp_path / "out.json"
    result = run_primctl("segment", cmu / "13_30.amc.gz", "--report", report)
    assert "13_30: 2465 frames" in result.stderr
    segments = json.loads(report.read_text())["segments"]
    assert segments[0]["start"] == 0 and segments[-1]["end"] == 2465
    assert all(a["end"] == b["start"] for a, b in zip(segments, segments[1:]))
    assert {s["source"] for s in segments} == {str(cmu / "13_30.amc.gz")}


def test_eval_segments_prints_the_table_with_baselines(tmp_path, cmu):
    report = tmp_path / "r.json"
    run_primctl("segment", cmu / "86_01.amc.gz", cmu / "13_30.amc.gz", "--report", report)
    result = run_primctl("eval", "segments", report, "--labels", cmu / "86.segments.txt",
                         cmu / "13_30.labels12.txt")
    lines = result.stdout.splitlines()
    assert "primctl" in lines[1] and "fixed 2 s" in lines[1] and "KernelCPD" in lines[1]
    rows = {line.split()[0]: line.split() for line in lines[3:]}
    assert set(rows) == {"86_01", "13_30", "total"}
    recall, precision = float(rows["86_01"][1]), float(rows["86_01"][2])
    assert 0.0 <= recall <= 1.0 and 0.0 < precision <= 1.0
    # fixed 2 s segments on 86_01: 19 boundaries
    assert rows["86_01"][6] == "(19)"


def test_eval_rejects_a_broken_report(tmp_path, cmu):
    report = tmp_path / "bad.json"
    report.write_text(json.dumps({"segments": [{"source": "a.amc", "start": 0, "end": 10},
                                               {"source": "a.amc", "start": 12, "end": 20}]}))
    result = run_primctl("eval", "segments", report, "--labels", cmu / "86.segments.txt", check=False)
    assert result.returncode == 2
    assert "segments[1]: starts at 12, the previous segment of a.amc ended at 10" in result.stderr


def test_segment_reports_a_malformed_file(tmp_path):
    bad = tmp_path / "bad.amc"
    bad.write_text(":FULLY-SPECIFIED\n1\nroot 1 2 x\n")
    result = run_primctl("segment", bad, "--report", tmp_path / "r.json", check=False)
    assert result.returncode == 2
    assert f"{bad}:3:" in result.stderr
    assert not (tmp_path / "r.json").exists()
