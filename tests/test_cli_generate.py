"""`assembly-sim generate`: dataset on disk, resume after interruption, bad input."""

import json

import pytest

from assembly_sim.cli import main
from assembly_sim.datasets import procedural
from assembly_sim.datasets.opener import load_dataset


def test_generate_writes_loadable_dataset(tmp_path, capsys):
    out = tmp_path / "ds"
    assert (
        main(["generate", "--category", "all", "--count", "2", "--seed", "5", "--out", str(out), "--obj"])
        == 0
    )
    ds = load_dataset(out)
    assert ds.ids == [f"{c}_{s:06d}" for c in procedural.CATEGORIES for s in (5, 6)]
    asm = ds.get("table_000006")
    ref = procedural.generate("table", 6)
    assert asm.n_parts == ref.n_parts and asm.order == ref.order
    assert (out / "table_000006" / "assembled.obj").read_text().count("\no part_") == asm.n_parts
    assert "dataset:" in capsys.readouterr().out


def test_generate_without_out_prints_summary(capsys):
    assert main(["generate", "--category", "chair", "--count", "3"]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[1].startswith("chair")


def test_interrupted_generate_resumes_without_rewriting(tmp_path, monkeypatch, capsys):
    out = tmp_path / "ds"
    real = procedural.generate
    calls = []

    def flaky(category, seed, **kw):
        calls.append(seed)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(category, seed, **kw)

    monkeypatch.setattr(procedural, "generate", flaky)
    assert main(["generate", "--category", "chair", "--count", "4", "--out", str(out)]) == 130
    first = out / "chair_000000" / "assembly.json"
    stamp = first.stat().st_mtime_ns
    assert not (out / "chair_000002" / "assembly.json").exists()
    monkeypatch.setattr(procedural, "generate", real)
    assert main(["generate", "--category", "chair", "--count", "4", "--out", str(out)]) == 0
    assert first.stat().st_mtime_ns == stamp  # finished work is kept, not regenerated
    assert len(load_dataset(out)) == 4


def test_generate_refuses_to_mix_settings(tmp_path, capsys):
    out = tmp_path / "ds"
    assert main(["generate", "--category", "chair", "--count", "1", "--out", str(out)]) == 0
    assert (
        main(["generate", "--category", "chair", "--count", "1", "--max-parts", "8", "--out", str(out)]) == 2
    )
    assert "other settings" in capsys.readouterr().err


@pytest.mark.parametrize(
    "args, message",
    [
        (["--category", "sofa"], "unknown category 'sofa'"),
        (["--count", "-1"], "--count must be >= 0"),
        (["--max-parts", "40"], "--max-parts must be between"),
    ],
)
def test_bad_arguments_are_one_line_errors(args, message, capsys):
    assert main(["generate", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_out_is_a_file(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["generate", "--count", "1", "--out", str(f)]) == 2
    assert "not a folder" in capsys.readouterr().err


def test_damaged_index_is_reported(tmp_path, capsys):
    out = tmp_path / "ds"
    assert main(["generate", "--count", "1", "--out", str(out)]) == 0
    (out / "index.json").write_text("{")
    assert main(["generate", "--count", "1", "--out", str(out)]) == 2
    assert "index.json" in capsys.readouterr().err
    json.loads((out / "chair_000000" / "assembly.json").read_text())  # untouched


def test_no_progress_hides_the_bars_of_generate_and_render(tmp_path, capsys):
    out = str(tmp_path / "ds")
    assert main(["generate", "--category", "table", "--count", "2", "--out", out]) == 0
    assert main(["render", out, "--size", "64"]) == 0
    shown = capsys.readouterr().err
    assert "generate" in shown and "render" in shown
    assert main(["generate", "--category", "table", "--count", "3", "--out", out, "--no-progress"]) == 0
    assert main(["render", out, "--size", "64", "--overwrite", "--no-progress"]) == 0
    assert capsys.readouterr().err == ""


def test_render_goes_on_past_a_broken_assembly(tmp_path, capsys):
    out = tmp_path / "ds"
    assert main(["generate", "--category", "table", "--count", "2", "--out", str(out), "--no-progress"]) == 0
    broken = out / "table_000000" / "points.npy"
    broken.write_bytes(broken.read_bytes()[:100])
    capsys.readouterr()
    assert main(["render", str(out), "--size", "48", "--no-progress"]) == 2
    captured = capsys.readouterr()
    assert captured.err.startswith(f"warning: {broken}: unreadable or truncated .npy")
    assert captured.err.count("\n") == 1 and "1 rendered, 0 already present" in captured.out
    assert (out / "table_000001" / "manual" / "manual.json").exists()
    assert not (out / "table_000000" / "manual").exists()


def test_preview_and_obj_extras(tmp_path):
    from PIL import Image

    out = tmp_path / "ds"
    assert main(["generate", "--category", "chair", "--count", "1", "--out", str(out), "--preview",
                 "--no-progress"]) == 0
    with Image.open(out / "chair_000000" / "preview.png") as img:
        assert img.size == (320, 320)
    assert not (out / "chair_000000" / "assembled.obj").exists()
