"""Encoders: shapes, padding independence, DINOv2 ViT-S/14 loading from a local weights file."""

from __future__ import annotations

import pytest
import torch

from assembly_sim.errors import UserError
from model.encoders import (
    ConvPatchEncoder,
    DinoPatchEncoder,
    DinoV2ViT,
    PointNetEncoder,
    StepEncoder,
    load_dinov2_weights,
)
from tests.common import assert_close
from tests.model_helpers import tiny_config


def test_pointnet_shapes_and_permutation_invariance():
    torch.manual_seed(0)
    enc = PointNetEncoder(32, (16, 16, 16, 32, 64)).eval()
    pts = torch.randn(5, 100, 3)
    out = enc(pts)
    assert out.shape == (5, 32)
    assert_close(enc(pts[:, torch.randperm(100)]), out, atol=1e-5)


def test_conv_patch_encoder_grid():
    enc = ConvPatchEncoder(48, 64, (8, 16, 16))
    assert enc.num_patches == 16
    assert enc(torch.rand(3, 1, 64, 64)).shape == (3, 16, 48)


@pytest.mark.parametrize("step_input", ["diff", "pair"])
def test_step_encoder_padding_does_not_leak(step_input):
    torch.manual_seed(0)
    cfg = tiny_config(step_input=step_input)
    enc = StepEncoder(cfg.model).eval()
    images = torch.rand(2, 4, 1, 64, 64)
    mask = torch.tensor([[True, True, True, True], [True, True, False, False]])
    out = enc(images, mask)
    assert out.shape == (2, 4, enc.num_patches, cfg.model.dim)
    assert torch.all(out[1, 2:] == 0)
    garbage = images.clone()
    garbage[1, 2:] = torch.rand(2, 1, 64, 64)
    assert_close(enc(garbage, mask)[1, :2], out[1, :2], atol=1e-6)
    alone = enc(images[1:, :2], mask[1:, :2])
    assert_close(alone[0], out[1, :2], atol=1e-5)


def test_dinov2_state_dict_uses_official_names():
    keys = set(DinoV2ViT().state_dict())
    for k in [
        "cls_token",
        "pos_embed",
        "mask_token",
        "patch_embed.proj.weight",
        "patch_embed.proj.bias",
        "blocks.0.norm1.weight",
        "blocks.0.attn.qkv.weight",
        "blocks.0.attn.qkv.bias",
        "blocks.0.attn.proj.weight",
        "blocks.0.ls1.gamma",
        "blocks.0.norm2.bias",
        "blocks.0.mlp.fc1.weight",
        "blocks.0.mlp.fc2.bias",
        "blocks.11.ls2.gamma",
        "norm.weight",
        "norm.bias",
    ]:
        assert k in keys, k
    shapes = DinoV2ViT().state_dict()
    assert shapes["pos_embed"].shape == (1, 1370, 384)
    assert shapes["blocks.0.attn.qkv.weight"].shape == (1152, 384)
    assert shapes["patch_embed.proj.weight"].shape == (384, 3, 14, 14)
    assert sum(v.numel() for v in shapes.values()) == pytest.approx(22.06e6, rel=0.01)


@pytest.mark.parametrize("fmt", ["pth", "safetensors", "reg4"])
def test_dinov2_loads_local_weights(tmp_path, fmt):
    torch.manual_seed(1)
    src = DinoV2ViT(n_registers=4 if fmt == "reg4" else 0)
    with torch.no_grad():
        for p in src.parameters():
            p.add_(torch.randn_like(p) * 0.02)  # make every parameter distinctive
    state = src.state_dict()
    path = tmp_path / ("w.safetensors" if fmt == "safetensors" else "w.pth")
    if fmt == "safetensors":
        from safetensors.torch import save_file

        save_file({k: v.contiguous() for k, v in state.items()}, str(path))
    else:
        torch.save(state, path)
    enc = DinoPatchEncoder(32, 28, str(path), freeze=True)
    got = enc.backbone.state_dict()
    assert got.keys() == state.keys()
    assert all(torch.equal(got[k], state[k]) for k in state)
    assert not any(p.requires_grad for p in enc.backbone.parameters())
    images = torch.rand(2, 1, 28, 28)
    src.eval()
    assert_close(enc.backbone(images.expand(-1, 3, -1, -1)), src(images.expand(-1, 3, -1, -1)), atol=1e-5)
    assert enc(images).shape == (2, 4, 32)


def test_dinov2_bad_weights_are_user_errors(tmp_path):
    with pytest.raises(UserError, match="not found"):
        load_dinov2_weights(DinoV2ViT(depth=1), tmp_path / "missing.pth")
    junk = tmp_path / "junk.pth"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(UserError, match="cannot read"):
        load_dinov2_weights(DinoV2ViT(depth=1), junk)
    other = tmp_path / "other.pth"
    torch.save({"fc.weight": torch.zeros(2, 2)}, other)
    with pytest.raises(UserError, match="not a DINOv2"):
        load_dinov2_weights(DinoV2ViT(depth=1), other)
    with pytest.raises(UserError, match="dino_weights"):
        DinoPatchEncoder(32, 28, None)


def test_grid_encoding_tells_patches_apart():
    from model.encoders import grid_encoding

    enc = grid_encoding(7, 64)
    assert enc.shape == (49, 64) and float(enc.abs().max()) <= 1.0
    d = torch.cdist(enc, enc)
    assert float(d[~torch.eye(49, dtype=torch.bool)].min()) > 0.1  # every patch position is distinct
