"""The results folder as the report reads it: record types checked, every HTML cell escaped."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from assembly_sim.cli import main
from assembly_sim.errors import UserError
from assembly_sim.evaluation import results
from assembly_sim.report import html as report_html

EVIL = "<script>alert(1)</script>"


def record(rid: str = "a", **change) -> dict:
    rec = {
        "id": rid, "category": "chair", "n_parts": 2, "assembly_sha256": "0" * 64,
        "geometry": {"scd": 0.001, "pa": 0.5, "sr": 0.0, "kt": 1.0, "part_cd": [0.001, 0.002]},
        "physics": None,
    }
    for path, value in change.items():
        *parents, last = path.split("__")
        at = rec
        for key in parents:
            at = at[key]
        at[last] = value
    return rec


def with_physics(**p) -> dict:
    gt = {"max_penetration_depth": 0.0, "interpenetrating_pairs": []}
    return record(physics={"prediction": {**gt, **p}, "ground_truth": gt})


def folder(tmp_path: Path, lines: list[str]) -> Path:
    out = tmp_path / "ev"
    out.mkdir()
    (out / "results.jsonl").write_text("".join(line + "\n" for line in lines))
    return out


@pytest.mark.parametrize(
    "bad, needle",
    [
        (record(geometry__scd="0.1"), "'geometry.scd' must be a finite number"),
        (record(geometry__pa=True), "'geometry.pa' must be a finite number"),
        (record(n_parts="2"), "'n_parts' must be a positive integer"),
        (record(category=5), "'category' must be a string"),
        (record(geometry__part_cd="x"), "'geometry.part_cd'"),
        (record(physics=[1]), "'physics' must be an object"),
        (record(physics={"prediction": {}}), "'physics.ground_truth' must be an object"),
        (with_physics(max_penetration_depth="deep"), "'physics.prediction.max_penetration_depth'"),
        (with_physics(interpenetrating_pairs=[[0, 9]]), "pairs of part indices below n_parts (2)"),
        (with_physics(displaced_parts=["0"]), "'physics.prediction.displaced_parts'"),
        (record(assembly_sha256=7), "'assembly_sha256' must be a string"),
    ],
    ids=["scd-string", "pa-bool", "n_parts-string", "category-int", "part_cd-string", "physics-list",
         "no-ground-truth", "P-string", "pair-out-of-range", "index-string", "digest-int"],
)
def test_report_names_the_file_line_and_field_of_a_mistyped_record(tmp_path, capsys, bad, needle):
    out = folder(tmp_path, [json.dumps(record("ok")), "", json.dumps(bad)])  # the bad one is line 3
    assert main(["report", str(out), "--no-pictures", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    assert str(out / "results.jsonl") in err[0] and "line 3 is not an evaluation record" in err[0], err
    assert needle in err[0], err
    assert not (out / "report.html").exists()


def test_a_corrupt_line_is_named_and_a_cut_last_line_is_dropped(tmp_path):
    out = folder(tmp_path, [json.dumps(record("a")), '{"id": ', json.dumps(record("b"))])
    with pytest.raises(UserError, match="line 2 is corrupt"):
        results.read_records(out)
    (out / "results.jsonl").write_text(json.dumps(record("a")) + "\n" + json.dumps(record("b"))[:30])
    assert [r["id"] for r in results.read_records(out)] == ["a"]


def test_valid_records_pass_with_physics_and_overflowed_distances(tmp_path):
    good = [record("a", geometry__scd=None, geometry__part_cd=[None, 0.1]),
            with_physics(interpenetrating_pairs=[[0, 1]], displaced_parts=[1], welded_stable=True,
                         final_poses=[[0.0] * 7, [1.0] * 7])]
    assert all(results.record_problem(r) is None for r in good)
    out = folder(tmp_path, [json.dumps(r) for r in good])
    text, data = report_html.build_report(out, pictures=False, progress=False)
    assert [r["id"] for r in data["assemblies"]][0] == "a"  # an overflowed SCD ranks as the worst


class Evil(dict):
    """A table row whose every value, whatever the column, is markup."""

    def __missing__(self, key):
        return EVIL


def test_every_table_cell_is_escaped_whatever_its_value():
    for table in (report_html._summary_table([Evil(scope="overall")]), report_html._assembly_table([Evil()])):
        assert EVIL not in table and "&lt;script&gt;" in table
        cells = table.count("<td")
        assert table.count("&lt;script&gt;") >= cells - 1  # all but the summary's scope cell


def test_run_json_text_in_the_report_is_escaped(tmp_path):
    out = folder(tmp_path, [json.dumps(record("a", category=EVIL))])
    (out / "run.json").write_text(json.dumps({"predictions_spec": EVIL, "dataset": EVIL,
                                              "options": {"mode": EVIL, "threshold": 0.01}}))
    text, _ = report_html.build_report(out, pictures=False, progress=False)
    assert EVIL not in text and text.count("&lt;script&gt;alert(1)&lt;/script&gt;") >= 4
