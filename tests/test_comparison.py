"""psl-gym compare: Case 3, sequence files, the CSV and the PNG."""

from __future__ import annotations

import csv

import pytest

from psl_gym.cli import main
from psl_gym.errors import FileFormatError
from psl_gym.experiments.comparison import (
    CASE3,
    compare_learners,
    read_sequence_file,
    sine_case,
    write_sequence_file,
)


def test_sine_case_is_the_papers_case_3_and_seeded():
    wave = sine_case(seed=3)
    assert len(wave) == 4000 and set(wave) == set(range(-10, 10))  # 20 levels
    assert wave == sine_case(seed=3) and wave != sine_case(seed=4)
    clean = sine_case(jitter_s=0.0)
    # 0.1 Hz at 20 Hz: a period of 200 samples (sin(2 pi) < 0 in floats: the zero crossing)
    assert sum(a != b for a, b in zip(clean[:200], clean[200:400], strict=True)) <= 1
    assert sum(a != b for a, b in zip(wave, clean, strict=True)) < 200  # minor fluctuations


def test_compare_writes_csv_and_png_with_one_row_per_predicted_event(tmp_path):
    cases = {"two demos": ["ABCABD", "ABCABD"], "robot": [[(1, 0), (0, 2), (1, 0), (0, 2)]]}
    results = compare_learners(cases, tmp_path, slearning_max_length=(2, 5))
    assert [r.learner for r in results[:4]] == ["PSL", "S-Learning m=2", "S-Learning m=5", "1MM"]
    rows = list(csv.DictReader((tmp_path / "comparison.csv").open()))
    assert len(rows) == 4 * (10 + 3)
    psl = [row for row in rows if row["case"] == "two demos" and row["learner"] == "PSL"]
    assert [int(row["event"]) for row in psl] == list(range(1, 11))
    assert int(psl[-1]["accumulated_errors"]) == results[0].errors == 6
    assert int(psl[-1]["model_size"]) == results[0].size
    assert (tmp_path / "comparison.png").read_bytes()[:4] == b"\x89PNG"


def test_case_3_psl_learns_faster_and_smaller_than_slearning():
    results = {r.learner: r for r in compare_learners({CASE3: [sine_case()]}, None, 10)}
    psl, slearning = results["PSL"], results["S-Learning m=10"]
    assert psl.errors < slearning.errors < results["1MM"].errors
    assert psl.size < slearning.size
    # in the last quarter S-Learning still creates patterns much faster than PSL hypotheses
    grown = {name: r.sizes[-1] - r.sizes[2999] for name, r in results.items()}
    assert grown["S-Learning m=10"] > 2 * grown["PSL"]


def test_sequence_files_text_and_json(tmp_path):
    (tmp_path / "demo.txt").write_text("A B C\n\nA B D\n")
    assert read_sequence_file(tmp_path / "demo.txt") == [["A", "B", "C"], ["A", "B", "D"]]
    sequences = [[(10, -10), (0, 1, 2)], [None, 1.5, "x"]]
    write_sequence_file(tmp_path / "task1.json.gz", sequences)
    assert read_sequence_file(tmp_path / "task1.json.gz") == [
        [(10, -10), (0, 1, 2)],
        [None, 1.5, "x"],
    ]
    with pytest.raises(ValueError, match="cannot be stored"):
        write_sequence_file(tmp_path / "bad.json", [[b"bytes"]])
    assert not (tmp_path / "bad.json").exists()


def test_bad_sequence_files(tmp_path):
    with pytest.raises(FileFormatError, match="nope.txt: no such file"):
        read_sequence_file(tmp_path / "nope.txt")
    (tmp_path / "empty.txt").write_text("\n")
    with pytest.raises(FileFormatError, match="holds no sequence"):
        read_sequence_file(tmp_path / "empty.txt")
    (tmp_path / "bad.json").write_text(
        '{"format": "psl-gym-sequences", "version": 1, "sequences": 3}'
    )
    with pytest.raises(FileFormatError, match="bad.json: 'sequences' must be a list"):
        read_sequence_file(tmp_path / "bad.json")


def test_command_line(tmp_path, capsys):
    (tmp_path / "case1.txt").write_text("A B A B A C\n")
    out = tmp_path / "out"
    assert main(["compare", "--out", str(out), "--no-sine", "--sequence-file",
                 str(tmp_path / "case1.txt"), "--slearning-m", "3"]) == 0  # fmt: skip
    printed = capsys.readouterr().out
    assert "case1: PSL: " in printed and "S-Learning m=3" in printed
    assert (out / "comparison.csv").exists() and (out / "comparison.png").exists()
    assert main(["compare", "--no-sine", "--sequence-file", str(tmp_path / "x.txt")]) == 2
    assert "x.txt: no such file" in capsys.readouterr().err
    assert main(["compare", "--no-sine", "--out", str(out)]) == 2
    assert main(["compare", "--jitter-s", "-1", "--out", str(out)]) == 2
    assert "--jitter-s must be in" in capsys.readouterr().err
    (tmp_path / "a-file").write_text("")
    assert main(["compare", "--out", str(tmp_path / "a-file" / "out")]) == 2  # not a folder
    assert "a-file" in capsys.readouterr().err


def test_cases_of_one_name_and_a_repeated_m_are_refused(tmp_path, capsys):
    (tmp_path / "sub").mkdir()
    for path in (tmp_path / "x.txt", tmp_path / "sub" / "x.txt"):
        path.write_text("A B A B\n")
    argv = ["compare", "--no-sine", "--out", str(tmp_path / "out")]
    files = ["--sequence-file", str(tmp_path / "x.txt")]
    twice = [*files, "--sequence-file", str(tmp_path / "sub" / "x.txt")]
    assert main([*argv, *twice]) == 2 and "two cases named 'x'" in capsys.readouterr().err
    assert main([*argv, *files, "--slearning-m", "3", "--slearning-m", "3"]) == 2
    assert "m given twice" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
