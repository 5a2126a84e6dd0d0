"""eval against labels and reports that do not line up with what was learned: labels past a recording's end, a
recording learned twice, two files of one name."""

import json
import re
import subprocess
import sys

from amc_pieces import every_other_frame, first_frames
from conftest import run_primctl


def _v_measure(output: str) -> float:
    """The V-measure of the total's primctl row of eval's table."""
    line = next(l for l in output.splitlines() if l.startswith("total") and "primctl" in l)
    return float(line.split()[6])


def _piece(cmu, folder, frames: int):
    """The first `frames` frames of 86_01 as an AMC beside its skeleton."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "86_01.amc").write_text(first_frames(cmu / "86_01.amc.gz", frames))
    (folder / "86_01.asf").write_text((cmu / "86.asf").read_text())
    return folder / "86_01.amc"


def test_labels_past_the_end_of_the_recording_are_not_scored(tmp_path, cmu):
    # Labels beyond the learned frames counted as frames of a perfectly matched unlearned node: appending a type
    # at frames the recording does not have raised V from 0.73 to 0.79 and added a "learned" type.
    report = tmp_path / "r.json"
    run_primctl("learn", cmu / "86_01.amc.gz", "--kb", tmp_path / "k.db", "--report", report)
    lines = (cmu / "86.segments.txt").read_text().splitlines()
    block = [l for l in lines[:next(k for k in range(1, len(lines)) if lines[k].startswith("86 "))] if l.strip()]
    exact, longer = tmp_path / "exact" / "86.segments.txt", tmp_path / "86.segments.txt"
    exact.parent.mkdir()
    exact.write_text("\n".join(block) + "\n")
    longer.write_text("\n".join(block + ["clap 12000 12000 12000"]) + "\n")
    plain = run_primctl("eval", report, "--labels", exact)
    extended = run_primctl("eval", report, "--labels", longer)
    assert _v_measure(extended.stdout) == _v_measure(plain.stdout)
    assert "clap" not in extended.stdout.split("names the labels suggest")[0]
    assert re.search(r"labels of 86_01 go to frame 12000, .*86_01.amc.gz in .*r.json has 4579 frames", extended.stderr)
    assert "--labels-rate" not in extended.stderr  # (a segment past the end fits no capture rate)


def test_a_recording_learned_twice_is_evaluated_twice(tmp_path, cmu):
    # kb report of a knowledge base that learned a recording again was refused by eval and show segments
    # ("starts at 0, the previous segment ... ended at ..."), although learning again is allowed.
    take = _piece(cmu, tmp_path / "a", 900)
    kb = tmp_path / "k.db"
    run_primctl("learn", take, "--kb", kb)
    run_primctl("learn", take, "--kb", kb)
    run_primctl("kb", "report", kb, "-o", tmp_path / "all.json")
    out = run_primctl("eval", tmp_path / "all.json", "--labels", cmu / "86.segments.txt").stdout
    assert re.search(r"^86_01\s+primctl", out, re.M) and re.search(r"^86_01 \(2\)\s*primctl", out, re.M), out
    run_primctl("show", "segments", tmp_path / "all.json", "-o", tmp_path / "all.png")
    assert (tmp_path / "all.png").stat().st_size > 0


def test_two_files_of_one_name_are_two_rows(tmp_path, cmu):
    # Two reports of recordings named alike (a/86_01.amc, b/86_01.amc): only the last was evaluated.
    reports = []
    for folder, frames in (("a", 600), ("b", 1200)):
        take = _piece(cmu, tmp_path / folder, frames)
        reports.append(tmp_path / f"{folder}.json")
        run_primctl("learn", take, "--kb", tmp_path / f"{folder}.db", "--report", reports[-1])
    both = run_primctl("eval", *reports, "--labels", cmu / "86.segments.txt").stdout
    assert "86_01 (2)" in both
    alone = run_primctl("eval", reports[1], "--labels", cmu / "86.segments.txt").stdout
    assert both != alone


def test_one_learning_given_twice_is_counted_once_and_reports_without_nodes_are_named(tmp_path, cmu):
    # The same report twice gave rows "86_01" and "86_01 (2)": the name suggestions' frames doubled, the baseline's
    # V changed. A segment report beside a learn report was refused as "the reports have no nodes".
    take = _piece(cmu, tmp_path / "a", 900)
    learned, segmented = tmp_path / "l.json", tmp_path / "s.json"
    run_primctl("learn", take, "--kb", tmp_path / "k.db", "--report", learned)
    run_primctl("segment", take, "--report", segmented)
    once = run_primctl("eval", learned, "--labels", cmu / "86.segments.txt")
    twice = run_primctl("eval", learned, learned, "--labels", cmu / "86.segments.txt")
    assert twice.stdout == once.stdout
    assert "l.json's run of" in twice.stderr and "counted once" in twice.stderr
    mixed = run_primctl("eval", segmented, learned, "--labels", cmu / "86.segments.txt", check=False)
    assert mixed.returncode == 3 and f"{segmented} has no nodes" in mixed.stderr, mixed.stderr


def test_naming_into_a_file_that_is_not_the_knowledge_base_leaves_it_as_it_was(tmp_path, cmu):
    # An empty file given as --kb became a 49 KB knowledge base although eval refused it.
    take = _piece(cmu, tmp_path / "a", 900)
    report = tmp_path / "l.json"
    run_primctl("learn", take, "--kb", tmp_path / "k.db", "--report", report)
    empty = tmp_path / "e.sqlite"
    empty.write_bytes(b"")
    result = run_primctl("eval", report, "--labels", cmu / "86.segments.txt", "--apply-names", "--kb", empty,
                         check=False)
    assert result.returncode == 5, result.stderr
    assert empty.read_bytes() == b""


def test_a_report_claiming_frames_up_to_2_63_is_scored_over_its_labels(tmp_path, cmu):
    # The frames past the labels are not scored, the note said; eval made an array of every frame the report
    # claimed first: 2^63 - 1 of them was an internal error (ValueError: array is too big), 10^9 a few GB.
    def report(end):
        path = tmp_path / f"r{end}.json"
        path.write_text(json.dumps({"segments": [{"source": "86_01", "start": 0, "end": 1000, "node": 1},
                                                 {"source": "86_01", "start": 1000, "end": end, "node": 2}]}))
        return path
    labels = cmu / "86.segments.txt"
    exact = run_primctl("eval", report(4579), "--labels", labels)
    huge = subprocess.run([sys.executable, "-m", "primctl.cli", "eval", report(2 ** 63 - 1), "--labels", labels],
                          capture_output=True, text=True, timeout=120)
    assert huge.returncode == 0, huge.stderr
    assert "has 9223372036854775807 frames: the rest is not scored" in huge.stderr
    assert _v_measure(huge.stdout) == _v_measure(exact.stdout)


def test_a_live_sessions_stream_in_a_knowledge_bases_report_is_left_out_of_eval_not_refused(tmp_path, cmu):
    # kb report of a knowledge base that learned 86_01 and then listened to a lab's stream (numbered from
    # 10^6): eval refused the whole report ("the first segment of lcm starts at 1000000, not 0").
    report = tmp_path / "r.json"
    run_primctl("learn", cmu / "86_01.amc.gz", "--report", report)
    whole = json.loads(report.read_text())
    whole["segments"] += [{"source": "lcm", "start": 10 ** 6, "end": 10 ** 6 + 500, "node": 1},
                          {"source": "lcm", "start": 10 ** 6 + 500, "end": 10 ** 6 + 900, "node": 2}]
    both = tmp_path / "both.json"
    both.write_text(json.dumps(whole))
    result = run_primctl("eval", both, "--labels", cmu / "86.segments.txt", check=False)
    assert result.returncode == 0, result.stderr
    assert "no labels for lcm" in result.stderr
    assert _v_measure(result.stdout) == _v_measure(run_primctl("eval", report, "--labels",
                                                               cmu / "86.segments.txt").stdout)


def test_eval_of_a_knowledge_bases_report_says_what_it_does_not_hold_rather_than_scoring_it_zero(tmp_path, cmu):
    # kb report wrote every segment with "decided": -1, "recognizing": [] and "predicted": [] (the knowledge base
    # keeps none of them): eval then said "told correctly before their end 0.00 (0 of 17 ...)" and "next-primitive
    # prediction top-1 0.00" for what learn's own report scores 0.59 and 0.38.
    kb, learned = tmp_path / "k.db", tmp_path / "learn.json"
    run_primctl("learn", cmu / "86_01.amc.gz", cmu / "86_09.amc.gz", "--kb", kb, "--report", learned)
    run_primctl("kb", "report", kb, "-o", tmp_path / "all.json")
    segments = json.loads((tmp_path / "all.json").read_text())["segments"]
    assert segments and not [s for s in segments if {"decided", "recognizing", "predicted"} & set(s)]
    labels = cmu / "86.segments.txt"
    from_kb = run_primctl("eval", tmp_path / "all.json", "--labels", labels).stdout
    for what in ("decision latency", "in-progress recognition", "next-primitive prediction"):
        assert (f"  {what}: not in the reports (a knowledge base does not keep it, so primctl kb report leaves it "
                f"out; learn --report has it)") in from_kb, from_kb
    assert "told correctly before their end" not in from_kb
    from_learn = run_primctl("eval", learned, "--labels", labels).stdout
    assert re.search(r"told correctly before their end 0\.[1-9]", from_learn), from_learn
    assert _v_measure(from_kb) == _v_measure(from_learn)


def test_a_report_whose_frame_rate_is_no_float_is_scored_and_drawn_as_one_without_it(tmp_path, cmu):
    # "frame_rates" of 400 digits (JSON integers have no bound) was an internal error (OverflowError) in eval and
    # show segments; Infinity Hz (Python's JSON reads it) was taken: a take of 0 seconds.
    segments = json.dumps([{"source": "86_01", "start": 0, "end": 1000, "node": 1},
                           {"source": "86_01", "start": 1000, "end": 4579, "node": 2}])
    plain = tmp_path / "plain.json"
    plain.write_text(f'{{"segments": {segments}}}')
    labels = cmu / "86.segments.txt"
    expected = run_primctl("eval", plain, "--labels", labels)
    for rate in ("9" * 400, "Infinity", "1e999"):
        report = tmp_path / "r.json"
        report.write_text(f'{{"segments": {segments}, "frame_rates": {{"86_01": {rate}}}}}')
        scored = run_primctl("eval", report, "--labels", labels, check=False)
        assert scored.returncode == 0, scored.stderr
        assert _v_measure(scored.stdout) == _v_measure(expected.stdout)
        drawn = run_primctl("show", "segments", report, "-o", tmp_path / "t.svg", check=False)
        assert drawn.returncode == 0, drawn.stderr
        assert "86_01: 2 segments, 4579 frames (38.2 s at 120 Hz)" in (tmp_path / "t.svg").read_text()


def _fixed_row(output: str) -> list[str]:
    """The 86_01 row's fixed 2 s baseline (recall, precision, count) of eval segments' table."""
    line = next(l for l in output.splitlines() if l.startswith("86_01"))
    return line.split()[4:7]


def test_a_copy_of_a_trial_at_another_rate_is_scored_against_labels_that_count_the_original_s_frames(tmp_path, cmu):
    # CMU's labels count 120 Hz frames; a 30 Hz copy of the trial (as many data sets resample CMU) was scored with
    # them as frames of its own: every boundary four times too late, recall 0.17 and a quarter of the labels. The
    # labels' rate is said (--labels-rate) and each recording's labels counted in its own frames; the note says so.
    import numpy as np

    from primctl.kinematics.asf_bvh import asf_hierarchy, asf_motion_as_bvh
    from primctl.mocap import read_amc, read_asf
    from primctl.mocap.bvh import write_bvh
    skeleton = read_asf(cmu / "86.asf")
    motion = read_amc(cmu / "86_01.amc.gz", skeleton=skeleton)
    hierarchy = asf_hierarchy(skeleton)
    names, frames = asf_motion_as_bvh(skeleton, hierarchy, motion.channel_names, motion.frames)
    reports = {}
    for rate, step in ((120, 1), (30, 4)):
        folder = tmp_path / f"at{rate}"
        folder.mkdir()
        write_bvh(folder / "86_01.bvh", hierarchy, names, np.unwrap(frames[::step], period=360.0, axis=0), rate)
        reports[rate] = folder / "seg.json"
        run_primctl("segment", folder / "86_01.bvh", "--report", reports[rate])
    labels = cmu / "86.segments.txt"
    original = run_primctl("eval", "segments", reports[120], "--labels", labels)
    unsaid = run_primctl("eval", "segments", reports[30], "--labels", labels)
    assert "give it: --labels-rate 120" in unsaid.stderr and "has 1145 frames" in unsaid.stderr, unsaid.stderr
    said = run_primctl("eval", "segments", reports[30], "--labels", labels, "--labels-rate", 120)
    assert "labels of 86_01 go to frame" not in said.stderr, said.stderr
    # The fixed 2 s segments are the same in time at both rates: against labels in the same frames, the same score.
    assert _fixed_row(said.stdout) == _fixed_row(original.stdout) != _fixed_row(unsaid.stdout)
    same = run_primctl("eval", "segments", reports[120], "--labels", labels, "--labels-rate", 120)
    assert same.stdout == original.stdout


def test_labels_counted_at_another_rate_keep_their_segments_in_time():
    from primctl.evaluation.labels import GroundTruth
    import numpy as np
    truth = GroundTruth("86_01", 4579, ["walk", "jump", "walk"], np.array([0, 550, 1150]),
                        np.array([[500, 600], [1101, 1201]]))
    quarter = truth.counted_at(0.25)
    assert quarter.frame_count == 1145 and quarter.labels == truth.labels
    np.testing.assert_array_equal(quarter.starts, [0, 138, 288])  # (550 / 4 = 137.5 and 1150 / 4 = 287.5)
    np.testing.assert_array_equal(quarter.boundary_windows, [[125, 150], [275, 301]])
    assert truth.counted_at(1) is truth


def test_labels_of_the_original_for_a_take_at_another_rate_say_which_rates_and_what_to_give(tmp_path, cmu):
    # A 60 Hz copy of 86_01 scored against the 120 Hz original's labels: "the labels go to frame 4579, the take
    # has 2290 frames: scored over those", and the first half of the labels scored against the whole take.
    folder = tmp_path / "half"
    folder.mkdir()
    (folder / "86_01.amc").write_text(every_other_frame(cmu / "86_01.amc.gz", 4579))
    (folder / "86_01.asf").write_text((cmu / "86.asf").read_text())
    report = tmp_path / "r.json"
    run_primctl("learn", folder / "86_01.amc", "--frame-rate", "60", "--kb", tmp_path / "k.db", "--report", report)
    labels = cmu / "86.segments.txt"
    plain = run_primctl("eval", report, "--labels", labels)
    note = next(line for line in plain.stderr.splitlines() if "labels of 86_01" in line)
    assert "go to frame 4579" in note and "has 2290 frames at 60 Hz" in note, note
    assert "at 120 Hz" in note and "--labels-rate 120" in note, note
    given = run_primctl("eval", report, "--labels", labels, "--labels-rate", "120")
    assert "labels of 86_01" not in given.stderr, given.stderr
    assert _v_measure(given.stdout) > _v_measure(plain.stdout) + 0.2, (given.stdout, plain.stdout)
    # The labels at the take's rate, written out by hand, score the same.
    halved = tmp_path / "86.segments.txt"
    lines = []
    for line in labels.read_text().splitlines():
        words = line.split()
        lines.append(line if len(words) != 4 else " ".join([words[0]] + [str(round(int(w) / 2)) for w in words[1:]]))
    halved.write_text("\n".join(lines) + "\n")
    by_hand = run_primctl("eval", report, "--labels", halved)
    assert abs(_v_measure(by_hand.stdout) - _v_measure(given.stdout)) < 0.02, (by_hand.stdout, given.stdout)
