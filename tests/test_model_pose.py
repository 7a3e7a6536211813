"""Pose model: encodings, RoPE, masks with 2..20 parts in one batch, equivariance without order."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from model.data import collate
from model.pose import PoseHead, PoseModel, apply_rope, keep_tokens, rope_tables, sinusoidal_encoding
from tests.common import assert_close
from tests.model_helpers import synthetic_samples, tiny_config


@torch.no_grad()
def _run(model: PoseModel, batch) -> torch.Tensor:
    return model(
        batch.points,
        batch.part_mask,
        batch.float_images(),
        batch.step_mask,
        batch.input_steps,
        batch.instance,
    )


def test_sinusoidal_encoding_formula():
    pe = sinusoidal_encoding(torch.tensor([0, 3]), 8, 100.0)
    assert pe.shape == (2, 8)
    for i in range(4):
        f = 100.0 ** (-2 * i / 8)
        assert math.isclose(float(pe[1, 2 * i]), math.sin(3 * f), abs_tol=1e-6)
        assert math.isclose(float(pe[1, 2 * i + 1]), math.cos(3 * f), abs_tol=1e-6)
    assert_close(pe[0, 1::2], torch.ones(4))


def test_rope_scores_depend_on_position_difference_only():
    torch.manual_seed(0)
    q, k = torch.randn(1, 1, 1, 16), torch.randn(1, 1, 1, 16)

    def score(pq: int, pk: int) -> float:
        cq, sq = rope_tables(torch.tensor([[pq]]), 16)
        ck, sk = rope_tables(torch.tensor([[pk]]), 16)
        return float((apply_rope(q, cq, sq) * apply_rope(k, ck, sk)).sum())

    assert math.isclose(score(5, 2), score(13, 10), rel_tol=1e-5)
    assert not math.isclose(score(5, 2), score(5, 4), rel_tol=1e-3)
    cos, sin = rope_tables(torch.tensor([[0]]), 16)
    assert_close(apply_rope(q, cos, sin), q)


def test_pose_head_starts_near_identity_and_is_unit():
    torch.manual_seed(0)
    head = PoseHead(32)
    with torch.no_grad():
        out = head(torch.randn(10, 32))
    assert_close(out[:, 3:].norm(dim=-1), torch.ones(10), atol=1e-6)
    assert float(out[:, 3].min()) > 0.9  # w close to 1 at initialisation
    assert_close(head.out.bias[3:], torch.tensor([1.0, 0.0, 0.0, 0.0]))


@pytest.mark.parametrize("drop_empty,bias", [(False, 0.0), (True, 3.0)])
def test_variable_part_counts_and_padding_do_not_affect_real_parts(drop_empty, bias):
    torch.manual_seed(0)
    cfg = tiny_config(drop_empty_patches=drop_empty, step_attention_bias=bias)
    model = PoseModel(cfg.model).eval()
    counts = [2, 7, 20, 13]
    samples = synthetic_samples(counts, cfg)
    batch = collate(samples)
    assert batch.points.shape[:2] == (4, 20) and batch.images.shape[1] == 20
    out = _run(model, batch)
    assert out.shape == (4, 20, 7)
    for b, s in enumerate(samples):
        alone = _run(model, collate([s]))
        assert_close(out[b, : counts[b]], alone[0], atol=1e-5, msg=f"manual {b}")
    # Garbage in the padding changes nothing for real parts.
    noisy = collate(samples)
    noisy.points[~noisy.part_mask] = torch.randn_like(noisy.points[~noisy.part_mask]) * 10
    noisy.images[~noisy.step_mask] = 255
    assert_close(_run(model, noisy)[noisy.part_mask], out[batch.part_mask], atol=1e-5)


def test_without_order_the_pose_model_is_permutation_equivariant():
    torch.manual_seed(0)
    cfg = tiny_config(use_pe=False, rope=False, instance_encoding=False)
    model = PoseModel(cfg.model).eval()
    sample = synthetic_samples([9], cfg, seed=3)[0]
    out = _run(model, collate([sample]))[0]
    perm = np.random.default_rng(0).permutation(9)
    permuted = dict(
        sample,
        points=sample["points"][perm],
        poses=sample["poses"][perm],
        group_ids=sample["group_ids"][perm],
        part_steps=sample["part_steps"][perm],
    )
    out_p = _run(model, collate([permuted]))[0]
    assert_close(out_p, out[perm], atol=1e-5)


def test_step_encodings_change_the_prediction():
    torch.manual_seed(0)
    cfg = tiny_config()
    model = PoseModel(cfg.model).eval()
    sample = synthetic_samples([6], cfg, seed=4)[0]
    a = _run(model, collate([sample]))
    b = _run(model, collate([dict(sample, part_steps=sample["part_steps"][::-1].copy())]))
    assert float((a - b).abs().max()) > 1e-4


@pytest.mark.parametrize("drop_empty", [False, True])
@torch.no_grad()
def test_one_encoding_serves_many_step_assignments(drop_empty):
    """What the order fit does: encode a manual once, decode it with several assignments of
    steps to parts (batch-expanded), as the whole network would for each."""
    torch.manual_seed(0)
    cfg = tiny_config(drop_empty_patches=drop_empty)
    model = PoseModel(cfg.model).eval()
    sample = synthetic_samples([6], cfg, seed=4)[0]
    batch = collate([sample])
    encoding = model.encode(batch.points, batch.part_mask, batch.float_images(), batch.step_mask)
    trials = torch.stack([batch.input_steps[0], batch.input_steps[0].flip(0), batch.input_steps[0] * 0])

    def tiled(t: torch.Tensor) -> torch.Tensor:
        return t.expand(3, *t.shape[1:])

    shared = model.decode(encoding.expand(3), tiled(batch.part_mask), tiled(batch.step_mask), trials,
                          tiled(batch.instance))
    for k in range(3):
        alone = model(batch.points, batch.part_mask, batch.float_images(), batch.step_mask, trials[k:k + 1],
                      batch.instance)
        assert_close(shared[k:k + 1], alone, atol=1e-5)
    assert float((shared[0] - shared[1]).abs().max()) > 1e-4  # the assignments differ


def test_dropping_empty_tokens_equals_masking_them():
    torch.manual_seed(0)
    memory = torch.randn(3, 10, 8)
    keep = torch.rand(3, 10) > 0.6
    keep[2] = False  # a row with nothing kept keeps its first token
    packed, mask, index = keep_tokens(memory, keep)
    assert torch.equal(torch.gather(memory, 1, index[..., None].expand(-1, -1, 8)), packed)
    assert packed.shape[1] == max(int(keep[:2].sum(1).max()), 1)
    q = torch.randn(3, 1, 4, 8)
    full_mask = keep.clone()
    full_mask[2, 0] = True
    a = F.scaled_dot_product_attention(
        q, memory[:, None], memory[:, None], attn_mask=full_mask[:, None, None]
    )
    b = F.scaled_dot_product_attention(q, packed[:, None], packed[:, None], attn_mask=mask[:, None, None])
    assert_close(a, b, atol=1e-6)


def test_multi_view_manuals_run_through_the_pose_model():
    from assembly_sim.manual import render_manual
    from model.data import make_sample
    from tests.common import box_table

    torch.manual_seed(0)
    cfg = tiny_config(step_input="pair", drop_empty_patches=True, step_attention_bias=2.0)
    asm = box_table()
    manual = render_manual(asm, views="multi", seed=3)
    assert manual.views[-1] == 0 and len(set(manual.views)) > 1
    batch = collate([make_sample(asm, manual, cfg)])
    out = _run(PoseModel(cfg.model).eval(), batch)
    assert out.shape == (1, 5, 7) and torch.isfinite(out).all()
