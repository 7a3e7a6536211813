"""Order learning: pair sampling, InfoNCE, Sinkhorn/Hungarian, and learning a known permutation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from model.data import collate
from model.order import (
    OrderModel,
    assign_steps,
    info_nce_loss,
    order_from_steps,
    predict_steps,
    sample_positive_pairs,
    similarity,
    sinkhorn,
    unit_features,
    unit_steps,
)
from tests.common import assert_close
from tests.model_helpers import tiny_config


def test_positive_pairs_take_one_member_per_group():
    mask = torch.tensor([[True, True, True, True, False], [True, True, True, False, False]])
    groups = torch.tensor([[0, 1, 1, 1, -1], [0, 0, 1, -1, -1]])
    for seed in range(5):
        bi, ui = sample_positive_pairs(mask, groups, torch.Generator().manual_seed(seed))
        pairs = sorted(zip(bi.tolist(), groups[bi, ui].tolist(), strict=True))
        assert pairs == [(0, 0), (0, 1), (1, 0), (1, 1)]
        assert bool(mask[bi, ui].all())
    picks = set()
    for seed in range(30):
        bi, ui = sample_positive_pairs(mask, groups, torch.Generator().manual_seed(seed))
        picks |= {int(u) for b, u in zip(bi, ui, strict=True) if b == 0 and groups[0, u] == 1}
    assert picks == {1, 2, 3}  # every member of the 3-leg group gets sampled


def test_info_nce_prefers_aligned_features():
    torch.manual_seed(0)
    f = torch.randn(2, 3, 8)
    mask = torch.ones(2, 3, dtype=torch.bool)
    groups = torch.arange(3).expand(2, 3)
    steps = torch.tensor([[2, 0, 1], [1, 2, 0]])
    aligned = torch.zeros(2, 3, 8)
    for b in range(2):
        aligned[b, steps[b]] = f[b] * 5
    good, acc = info_nce_loss(f * 5, aligned, mask, steps, groups, 0.75)
    bad, _ = info_nce_loss(f * 5, torch.randn(2, 3, 8), mask, steps, groups, 0.75)
    assert float(good) < float(bad)
    assert float(acc) == 1.0


def test_sinkhorn_and_hungarian():
    rng = np.random.default_rng(0)
    sim = rng.normal(size=(6, 6))
    p = sinkhorn(sim, 50)
    assert_close(p.sum(0), np.ones(6), atol=1e-6)
    assert_close(p.sum(1), np.ones(6), atol=1e-6)
    perm = rng.permutation(6)
    sim = np.full((6, 6), -1.0)
    sim[np.arange(6), perm] = 3.0
    assert assign_steps(sim).tolist() == perm.tolist()
    assert assign_steps(sim, sinkhorn_iters=5).tolist() == perm.tolist()
    assert order_from_steps(np.array([2, 0, 1])) == [1, 2, 0]
    assert order_from_steps(np.array([1, 0, 1, 0])) == [1, 3, 0, 2]  # multi-part ties by index
    with pytest.raises(ValueError):
        assign_steps(np.zeros((3, 2)))


def test_group_units_for_multi_part():
    feats = torch.tensor([[[1.0, 0.0], [3.0, 0.0], [0.0, 2.0], [9.0, 9.0]]])
    mask = torch.tensor([[True, True, True, False]])
    gid = torch.tensor([[0, 0, 1, -1]])
    units, umask, uop = unit_features(feats, mask, gid, multi_part=True)
    assert_close(units[0], [[2.0, 0.0], [0.0, 2.0]])
    assert umask.tolist() == [[True, True]]
    assert unit_steps(torch.tensor([[1, 1, 0, -1]]), mask, uop, 2).tolist() == [[1, 0]]


def _class_samples(rng: np.random.Generator, n_manuals: int, size: int) -> list[dict]:
    """Manuals whose parts (boxes of class-specific proportions) each show up as a class-specific
    blob in their step's difference image: learning the order means matching the two."""
    classes = 6
    dims = np.array(
        [
            [0.4, 0.05, 0.05],
            [0.05, 0.4, 0.05],
            [0.05, 0.05, 0.4],
            [0.3, 0.3, 0.02],
            [0.02, 0.3, 0.3],
            [0.15, 0.15, 0.15],
        ]
    )
    out = []
    for k in range(n_manuals):
        n = int(rng.integers(3, classes + 1))
        cls = rng.permutation(classes)[:n]
        pts = (rng.random((n, 64, 3)) - 0.5) * dims[cls][:, None, :]
        steps = rng.permutation(n)
        images = np.zeros((n, size, size), np.uint8)
        cell = size // 3
        for i in range(n):
            r, c = divmod(int(cls[i]), 3)
            images[steps[i], r * cell : (r + 1) * cell, c * cell : (c + 1) * cell] = 255
        out.append(
            {
                "id": np.array(f"m{k}"),
                "category": np.array("syn"),
                "points": pts.astype(np.float32),
                "poses": np.tile([0, 0, 0, 1, 0, 0, 0], (n, 1)).astype(np.float32),
                "group_ids": np.arange(n),
                "order": np.argsort(steps),
                "part_steps": steps.astype(np.int64),
                "images": images,
            }
        )
    return out


@pytest.mark.parametrize("sizes", [False, True], ids=["features", "with-size-features"])
def test_order_model_recovers_a_known_permutation(sizes):
    torch.manual_seed(0)
    cfg = tiny_config(order_size_features=sizes)
    model = OrderModel(cfg.model)
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    rng = np.random.default_rng(0)
    gen = torch.Generator().manual_seed(0)
    for _ in range(60):
        batch = collate(_class_samples(rng, 8, cfg.model.image_size))
        parts, steps = model(
            batch.points, batch.part_mask, batch.float_images(), batch.step_mask, batch.extents
        )
        loss, _ = info_nce_loss(
            parts, steps, batch.part_mask, batch.gt_steps, batch.group_ids, model.temperature, gen
        )
        opt.zero_grad()
        loss.backward()
        opt.step()
    model.eval()
    test = collate(_class_samples(np.random.default_rng(123), 16, cfg.model.image_size))
    pred = predict_steps(
        model,
        test.points,
        test.part_mask,
        test.group_ids,
        test.float_images(),
        test.step_mask,
        0,
        test.extents,
    )
    acc = np.mean([np.mean(p == test.gt_steps[b, : len(p)].numpy()) for b, p in enumerate(pred)])
    assert acc >= 0.95, acc
    parts, steps = model(test.points, test.part_mask, test.float_images(), test.step_mask, test.extents)
    assert similarity(parts, steps, model.temperature).shape == (
        16,
        test.part_mask.shape[1],
        test.step_mask.shape[1],
    )


def test_line_boxes_measure_the_lines_of_each_step_image():
    from model.order import line_boxes

    images = torch.zeros(1, 2, 1, 10, 20)
    images[0, 0, 0, 2:5, 4:14] = 1.0
    assert_close(line_boxes(images), torch.tensor([[[0.5, 0.3, 0.45, 0.35], [0.0, 0.0, 0.0, 0.0]]]))


def test_size_features_need_the_extents():
    cfg = tiny_config(order_size_features=True)
    batch = collate(_class_samples(np.random.default_rng(0), 2, cfg.model.image_size))
    assert_close(
        batch.extents[batch.part_mask], (batch.points.amax(2) - batch.points.amin(2))[batch.part_mask]
    )
    with pytest.raises(ValueError, match="extents are required"):
        OrderModel(cfg.model)(batch.points, batch.part_mask, batch.float_images(), batch.step_mask)


def test_equivalent_parts_take_their_group_steps_in_index_order():
    from model.order import canonical_group_steps

    steps = np.array([4, 0, 3, 1, 2])
    groups = np.array([0, 1, 0, 1, 0])
    assert canonical_group_steps(steps, groups).tolist() == [2, 0, 3, 1, 4]


def test_multi_part_manuals_assign_one_step_per_group():
    from assembly_sim.manual import render_manual
    from model.data import make_sample
    from tests.common import box_table

    torch.manual_seed(0)
    cfg = tiny_config(multi_part=True)
    asm = box_table()
    batch = collate([make_sample(asm, render_manual(asm, multi_part=True), cfg)])
    assert batch.step_mask.sum() == 2
    model = OrderModel(cfg.model).eval()
    steps = predict_steps(
        model, batch.points, batch.part_mask, batch.group_ids, batch.float_images(), batch.step_mask
    )[0]
    assert sorted(set(steps.tolist())) == [0, 1] and len(set(steps[1:].tolist())) == 1


def test_a_penalty_moves_parts_to_the_steps_it_favours():
    from assembly_sim.manual import render_manual
    from model.data import make_sample
    from model.order import canonical_group_steps
    from tests.common import box_table

    torch.manual_seed(0)
    cfg = tiny_config()
    asm = box_table()
    batch = collate([make_sample(asm, render_manual(asm), cfg)])
    model = OrderModel(cfg.model).eval()
    args = (batch.points, batch.part_mask, batch.group_ids, batch.float_images(), batch.step_mask, 0,
            batch.extents)
    n = asm.n_parts
    wanted = np.roll(np.arange(n), 1)
    penalty = np.full((n, n), 1e3)
    penalty[np.arange(n), wanted] = 0.0
    steps = predict_steps(model, *args, penalty=[penalty])[0]
    assert np.array_equal(steps, canonical_group_steps(wanted, np.asarray(asm.group_ids)))
    assert np.array_equal(predict_steps(model, *args, penalty=[None])[0], predict_steps(model, *args)[0])
    multi = OrderModel(tiny_config(multi_part=True).model).eval()
    with pytest.raises(ValueError, match="single-part"):
        predict_steps(multi, *args, penalty=[penalty])
