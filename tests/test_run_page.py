"""index.html's content from a summary (the browser test is in test_run.py)."""

import json

from bruce_drake.run_page import flatten, format_value, render, write_run_page


def test_figures_read_as_a_person_reads_them():
    assert format_value(0.0123456) == "0.01235"
    assert format_value(True) == "yes" and format_value(False) == "no"
    assert format_value([1.0, -2.5e-5, 3]) == "[1, -2.5e-05, 3]"
    assert format_value(None) == "-"
    assert format_value(float("nan")) == "nan"


def test_nested_groups_become_rows_and_records_become_tables():
    summary = {"fell": False, "estimator_flag_fractions": {}, "gait": {"steps": 3, "width_m": 0.15},
               "pushes": [{"time_s": 1.0, "recovered": True}, {"time_s": 3.5, "recovered": False, "extra": 1}]}
    rows, tables = flatten(summary)
    assert rows == [("fell", False), ("estimator_flag_fractions", "-"), ("gait.steps", 3), ("gait.width_m", 0.15)]
    assert tables == [("pushes", summary["pushes"])]
    page = render(summary, ["com.png"], True, ["summary.json"])
    assert "<th>gait.width_m</th>" in page
    assert "<th>extra</th>" in page  # a column any record has
    assert '<iframe src="recording.html"' in page and 'src="com.png"' in page


def test_page_escapes_text_and_says_what_is_missing():
    page = render({"scenario": "<b>x</b>"}, [], False, [])
    assert "<b>x</b>" not in page and "&lt;b&gt;x&lt;/b&gt;" in page
    assert "No recording" in page and "No plots" in page


def test_run_page_lists_the_directorys_plots(tmp_path):
    (tmp_path / "summary.json").write_text(json.dumps({"scenario": "s", "plots": ["b.png", "gone.png"]}))
    for name in ("a.png", "b.png"):
        (tmp_path / name).write_bytes(b"")
    page = write_run_page(tmp_path).read_text()
    # The summary's plots first, then any other picture (snapshots); none that is not there.
    assert page.index('src="b.png"') < page.index('src="a.png"')
    assert "gone.png" not in page
    assert "recording.html" not in page.split('<h2 id="recording">')[1].split("</h2>")[0]
