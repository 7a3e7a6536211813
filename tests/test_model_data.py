"""Model inputs: image preparation, cached samples, padded batches; configs."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from assembly_sim.datasets.opener import load_dataset
from assembly_sim.errors import UserError
from assembly_sim.manual import render_manual
from model.config import load_config
from model.data import (
    build_cache,
    collate,
    instance_indices,
    load_sample,
    make_sample,
    resize_max,
    subsample_points,
)
from tests.common import box_stack, box_table
from tests.model_helpers import tiny_config, write_box_dataset


def test_resize_keeps_thin_lines():
    img = np.zeros((1, 224, 224), np.uint8)
    img[0, 100, :] = 255  # a one-pixel line survives a 4x downscale
    img[0, :, 37] = 255
    small = resize_max(img, 56)
    assert small.shape == (1, 56, 56)
    assert small[0, 25].min() == 255 and small[0, :, 9].min() == 255
    assert (small == 255).sum() < 2 * 56


@pytest.mark.parametrize("variant", ["diff", "pair", "final"])
def test_sample_contents_follow_the_config(variant):
    asm = box_table()
    manual = render_manual(asm)
    cfg = (
        tiny_config(step_input="pair")
        if variant == "pair"
        else tiny_config(conditioning=variant)
        if variant == "final"
        else tiny_config()
    )
    if variant == "final":
        cfg.model.use_pe = False
    s = make_sample(asm, manual, cfg)
    assert s["points"].shape == (5, 1000, 3) and s["poses"].shape == (5, 7)
    assert s["part_steps"].tolist() == asm.steps.tolist()
    expect = 1 if variant == "final" else 5
    assert s["images"].shape == (expect, 64, 64)
    first = manual.diffs[0] if variant == "diff" else 255 - manual.images[0 if variant == "pair" else -1]
    assert np.array_equal(s["images"][0], resize_max(first[None], 64)[0])
    assert s["images"].max() == 255 and np.mean(s["images"] > 0) < 0.3  # lines bright on black


def test_make_sample_rejects_mismatches():
    asm = box_table()
    with pytest.raises(UserError, match="multi-part"):
        make_sample(asm, render_manual(asm), tiny_config(multi_part=True))
    with pytest.raises(UserError, match="maximum"):
        make_sample(asm, render_manual(asm), tiny_config(max_parts=4))
    multi = make_sample(asm, render_manual(asm, multi_part=True), tiny_config(multi_part=True))
    assert len(multi["images"]) == 2 and len(set(multi["part_steps"][1:].tolist())) == 1


def test_collate_pads_and_masks():
    cfg = tiny_config()
    samples = [make_sample(a, render_manual(a), cfg) for a in (box_stack(2), box_table(), box_stack(3))]
    b = collate(samples)
    assert b.points.shape == (3, 5, 1000, 3) and b.images.shape == (3, 5, 1, 64, 64)
    assert b.part_mask.sum(1).tolist() == [2, 5, 3] == b.step_mask.sum(1).tolist()
    assert b.gt_steps[0, 2:].tolist() == [-1, -1, -1] and torch.all(b.images[0, 2:] == 0)
    assert b.instance[1].tolist() == [0, 0, 1, 2, 3]
    assert instance_indices(np.array([1, 0, 1, 1, 0])).tolist() == [0, 0, 1, 2, 1]
    sub = subsample_points(b.points, 10, torch.Generator().manual_seed(0))
    assert sub.shape == (3, 5, 10, 3)
    flat = b.points[0, 0]
    assert all(any(torch.equal(p, q) for q in flat) for p in sub[0, 0])


def test_cache_is_reused_and_rebuilt_when_the_manual_changes(tmp_path):
    data = write_box_dataset(tmp_path / "data")
    ds = load_dataset(data)
    cfg = tiny_config()
    paths = build_cache(ds, cfg, tmp_path / "cache", progress=False)
    assert len(paths) == len(ds) and all(p.exists() for p in paths)
    stamps = [p.stat().st_mtime_ns for p in paths]
    assert [p.stat().st_mtime_ns for p in build_cache(ds, cfg, tmp_path / "cache", progress=False)] == stamps
    manual_json = ds.assembly_dir(ds.ids[0]) / "manual" / "manual.json"
    meta = json.loads(manual_json.read_text())
    meta["metadata"]["note"] = "re-rendered"
    manual_json.write_text(json.dumps(meta))
    again = build_cache(ds, cfg, tmp_path / "cache", progress=False)
    assert again[0].stat().st_mtime_ns != stamps[0] and again[1].stat().st_mtime_ns == stamps[1]
    assert str(load_sample(again[0])["id"]) == ds.ids[0]


def test_shipped_configs_load():
    for name in ("cpu", "cpu_no_order", "cpu_final_image", "cpu_multipart", "cpu_multiview", "paper", "tiny"):
        cfg = load_config(name)
        assert cfg.name == name
    assert load_config("cpu").uses_order and not load_config("cpu_no_order").uses_order
    assert load_config("paper").model.layers == 8 and load_config("paper").model.dim == 768
    with pytest.raises(UserError, match="shipped configs"):
        load_config("nonexistent")
    with pytest.raises(UserError, match="must be int"):
        load_config("tiny", ["model.layers=2.5"])
