"""Feature extractors: a PointNet for parts and patch encoders for step diagrams.

- :class:`PointNetEncoder`: PointNet without the spatial transformer (1D convolutions
  3-64-64-64-128-1024, max-pool) then a linear layer to D, as the authors' code.
- :class:`ConvPatchEncoder`: a small strided CNN trained from scratch that turns a 1 x H x W
  line image into an (H/16) x (W/16) grid of patch tokens.
- :class:`DinoV2ViT`: the DINOv2 ViT-S/14 architecture with the official state-dict key names
  (``patch_embed.proj.weight``, ``blocks.N.attn.qkv.weight``, ``blocks.N.ls1.gamma``, ...), loaded
  only from a local weights file (:func:`load_dinov2_weights`); nothing is downloaded.
- :class:`StepEncoder`: the one interface the order and pose models use: per step K patch
  tokens of width D, for difference images or (multi-view) consecutive image pairs.

Images are float tensors in [0, 1] with lines bright on a dark background.
"""

from __future__ import annotations

import math
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

from assembly_sim.errors import UserError
from model.config import ModelConfig


class PointNetEncoder(nn.Module):
    """PointNet (no spatial transformer): shared per-point MLP as 1D convs, max-pool, linear to D."""

    def __init__(self, dim: int, channels: list[int] | tuple[int, ...] = (64, 64, 64, 128, 1024)) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        prev = 3
        for c in channels:
            layers += [nn.Conv1d(prev, c, 1), nn.BatchNorm1d(c), nn.ReLU(inplace=True)]
            prev = c
        self.mlp = nn.Sequential(*layers)
        self.proj = nn.Linear(prev, dim)

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        """``points (M, P, 3)`` -> features ``(M, D)``."""
        x = self.mlp(points.transpose(1, 2))
        return self.proj(x.amax(dim=2))


class _ResBlock(nn.Module):
    def __init__(self, c: int) -> None:
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(c, c, 3, padding=1),
            nn.GroupNorm(8, c),
            nn.GELU(),
            nn.Conv2d(c, c, 3, padding=1),
            nn.GroupNorm(8, c),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.gelu(x + self.body(x))


def grid_encoding(grid: int, dim: int, temperature: float = 100.0) -> torch.Tensor:
    """Fixed 2D sine-cosine encoding ``(grid * grid, dim)`` of patch (row, column), row-major.

    Half of the channels encode the row, half the column, each as sin/cos pairs over
    ``dim / 4`` frequencies; values lie in [-1, 1] like the normalised features they join.
    """
    quarter = dim // 4
    freq = temperature ** (-torch.arange(quarter, dtype=torch.float32) / max(1, quarter))
    rows, cols = torch.meshgrid(torch.arange(grid), torch.arange(grid), indexing="ij")
    parts = []
    for coord in (rows.reshape(-1), cols.reshape(-1)):
        angle = coord.float()[:, None] * freq
        parts += [torch.sin(angle), torch.cos(angle)]
    out = torch.cat(parts, dim=1)
    return F.pad(out, (0, dim - out.shape[1]))


class ConvPatchEncoder(nn.Module):
    """Strided CNN patch encoder: ``(M, 1, H, W)`` -> ``(M, K, D)`` with ``K = (H/2^s) * (W/2^s)``.

    Each stage halves the resolution (``len(channels) + 1`` halvings in all) and all but the first
    are followed by ``res_blocks`` residual 3x3 blocks. Where a part appears in the diagram is
    what locates it, so every token carries its patch position from the start: a fixed 2D
    sine-cosine encoding of (row, column) plus a learned correction.
    """

    def __init__(
        self,
        dim: int,
        image_size: int,
        channels: list[int] | tuple[int, ...] = (32, 64, 128),
        res_blocks: int = 1,
    ) -> None:
        super().__init__()
        stages: list[nn.Module] = [
            nn.Conv2d(1, channels[0], 5, stride=2, padding=2),
            nn.GroupNorm(8, channels[0]),
            nn.GELU(),
        ]
        prev = channels[0]
        for c in channels[1:]:
            stages += [nn.Conv2d(prev, c, 3, stride=2, padding=1), nn.GroupNorm(8, c), nn.GELU()]
            stages += [_ResBlock(c) for _ in range(res_blocks)]
            prev = c
        stages += [nn.Conv2d(prev, dim, 3, stride=2, padding=1)]
        self.net = nn.Sequential(*stages)
        self.grid = image_size // 2 ** (len(channels) + 1)
        self.pos = nn.Parameter(torch.zeros(1, self.grid * self.grid, dim))
        self.register_buffer("grid_encoding", grid_encoding(self.grid, dim)[None], persistent=False)
        self.norm = nn.LayerNorm(dim)
        self.out_dim = dim

    @property
    def num_patches(self) -> int:
        """Tokens per image K."""
        return self.grid * self.grid

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """``images (M, 1, H, W)`` in [0, 1] -> patch tokens ``(M, K, D)``."""
        x = self.net(images).flatten(2).transpose(1, 2)
        return self.norm(x) + self.grid_encoding + self.pos


# --------------------------------------------------------------------------------------------
# DINOv2 ViT-S/14 (official architecture and parameter names)


class _PatchEmbed(nn.Module):
    def __init__(self, patch: int, dim: int) -> None:
        super().__init__()
        self.proj = nn.Conv2d(3, dim, patch, stride=patch)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.proj(x).flatten(2).transpose(1, 2)


class _Attention(nn.Module):
    def __init__(self, dim: int, heads: int) -> None:
        super().__init__()
        self.heads = heads
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, n, c = x.shape
        q, k, v = self.qkv(x).reshape(b, n, 3, self.heads, c // self.heads).permute(2, 0, 3, 1, 4)
        y = F.scaled_dot_product_attention(q, k, v)
        return self.proj(y.transpose(1, 2).reshape(b, n, c))


class _Mlp(nn.Module):
    def __init__(self, dim: int, hidden: int) -> None:
        super().__init__()
        self.fc1 = nn.Linear(dim, hidden)
        self.act = nn.GELU()
        self.fc2 = nn.Linear(hidden, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc2(self.act(self.fc1(x)))


class _LayerScale(nn.Module):
    def __init__(self, dim: int, init: float = 1e-5) -> None:
        super().__init__()
        self.gamma = nn.Parameter(torch.full((dim,), init))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.gamma


class _Block(nn.Module):
    def __init__(self, dim: int, heads: int, mlp_ratio: float = 4.0) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, eps=1e-6)
        self.attn = _Attention(dim, heads)
        self.ls1 = _LayerScale(dim)
        self.norm2 = nn.LayerNorm(dim, eps=1e-6)
        self.mlp = _Mlp(dim, int(dim * mlp_ratio))
        self.ls2 = _LayerScale(dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.ls1(self.attn(self.norm1(x)))
        return x + self.ls2(self.mlp(self.norm2(x)))


class DinoV2ViT(nn.Module):
    """DINOv2 vision transformer (ViT-S/14 by default) returning normalised patch tokens.

    Parameter names follow the official release (``cls_token``, ``pos_embed``, ``mask_token``,
    ``patch_embed.proj``, ``blocks.N.{norm1,attn.qkv,attn.proj,ls1.gamma,norm2,mlp.fc1,mlp.fc2,
    ls2.gamma}``, ``norm``; ``register_tokens`` for the ``_reg`` variants), so its state dict
    loads unchanged. Positional embeddings (trained at 518 px, a 37 x 37 grid) are interpolated
    bicubically to the input grid as the official code does.
    """

    MEAN = (0.485, 0.456, 0.406)
    STD = (0.229, 0.224, 0.225)

    def __init__(
        self,
        dim: int = 384,
        depth: int = 12,
        heads: int = 6,
        patch: int = 14,
        train_size: int = 518,
        n_registers: int = 0,
    ) -> None:
        super().__init__()
        self.patch = patch
        self.embed_dim = dim
        self.patch_embed = _PatchEmbed(patch, dim)
        grid = train_size // patch
        self.cls_token = nn.Parameter(torch.zeros(1, 1, dim))
        self.pos_embed = nn.Parameter(torch.randn(1, grid * grid + 1, dim) * 0.02)
        self.mask_token = nn.Parameter(torch.zeros(1, dim))
        self.register_tokens = nn.Parameter(torch.zeros(1, n_registers, dim)) if n_registers else None
        self.blocks = nn.ModuleList(_Block(dim, heads) for _ in range(depth))
        self.norm = nn.LayerNorm(dim, eps=1e-6)
        self.register_buffer("_mean", torch.tensor(self.MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("_std", torch.tensor(self.STD).view(1, 3, 1, 1), persistent=False)

    def _pos_embed(self, h: int, w: int) -> torch.Tensor:
        n = self.pos_embed.shape[1] - 1
        m = int(math.sqrt(n))
        if h == m and w == m:
            return self.pos_embed
        cls_pos, patch_pos = self.pos_embed[:, :1], self.pos_embed[:, 1:]
        # The official code scales by (grid + 0.1) / M to dodge floating-point rounding of the size.
        patch_pos = F.interpolate(
            patch_pos.reshape(1, m, m, -1).permute(0, 3, 1, 2).float(),
            scale_factor=((h + 0.1) / m, (w + 0.1) / m),
            mode="bicubic",
        )
        patch_pos = patch_pos.permute(0, 2, 3, 1).reshape(1, h * w, -1).to(self.pos_embed.dtype)
        return torch.cat([cls_pos, patch_pos], dim=1)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """``images (M, 3, H, W)`` in [0, 1] -> normalised patch tokens ``(M, (H/14)(W/14), 384)``."""
        x = (images - self._mean) / self._std
        h, w = x.shape[2] // self.patch, x.shape[3] // self.patch
        x = self.patch_embed(x)
        x = torch.cat([self.cls_token.expand(x.shape[0], -1, -1), x], dim=1) + self._pos_embed(h, w)
        if self.register_tokens is not None:
            x = torch.cat([x[:, :1], self.register_tokens.expand(x.shape[0], -1, -1), x[:, 1:]], dim=1)
        for blk in self.blocks:
            x = blk(x)
        n_special = 1 + (0 if self.register_tokens is None else self.register_tokens.shape[1])
        return self.norm(x)[:, n_special:]


def load_dinov2_weights(model: DinoV2ViT, path: str | Path) -> None:
    """Load a local DINOv2 state dict (``.pth``/``.pt`` via ``torch.load(weights_only=True)`` or
    ``.safetensors``) into ``model``; a missing or mismatching file raises :class:`UserError`."""
    path = Path(path)
    if not path.is_file():
        raise UserError("DINOv2 weights file not found (set model.dino_weights to a local file)", path)
    try:
        if path.suffix == ".safetensors":
            from safetensors.torch import load_file

            state = load_file(str(path))
        else:
            state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # noqa: BLE001 - any unreadable file is the user's input problem
        raise UserError(f"cannot read DINOv2 weights ({type(err).__name__}: {err})", path) from None
    if isinstance(state, dict) and "model" in state and isinstance(state["model"], dict):
        state = state["model"]
    if not isinstance(state, dict):
        raise UserError("not a state dict", path)
    # Checkpoints saved with block chunking name blocks "blocks.0.N."; the hub release does not.
    if any(k.startswith("blocks.0.0.") for k in state):
        state = {_unchunk(k): v for k, v in state.items()}
    own = model.state_dict()
    missing = sorted(set(own) - set(state))
    bad = [k for k in own if k in state and state[k].shape != own[k].shape and k != "pos_embed"]
    if missing or bad:
        what = f"missing {missing[:3]}" if missing else f"shape mismatch at {bad[:3]}"
        raise UserError(f"not a DINOv2 ViT-S/14 state dict ({what})", path)
    state = {k: v for k, v in state.items() if k in own}
    if state["pos_embed"].shape != own["pos_embed"].shape:
        model.pos_embed = nn.Parameter(torch.empty_like(state["pos_embed"]))
    model.load_state_dict(state, strict=True)


def _unchunk(key: str) -> str:
    parts = key.split(".")
    if parts[0] == "blocks" and len(parts) > 2 and parts[2].isdigit():
        return ".".join([parts[0], *parts[2:]])
    return key


class DinoPatchEncoder(nn.Module):
    """DINOv2 ViT-S/14 backbone (1-channel images repeated to RGB) plus a linear map to D."""

    def __init__(
        self, dim: int, image_size: int, weights: str | None, freeze: bool = True, pretrained: bool = True
    ) -> None:
        super().__init__()
        if pretrained:
            if not weights:
                raise UserError(
                    "image_encoder 'dinov2_vits14' needs model.dino_weights (a local weights file)"
                )
            self.backbone = DinoV2ViT(n_registers=_count_registers(weights))
            load_dinov2_weights(self.backbone, weights)
        else:
            self.backbone = DinoV2ViT()  # weights come from a Manual-PA checkpoint
        self.freeze = freeze
        if freeze:
            self.backbone.requires_grad_(False)
        self.proj = nn.Linear(self.backbone.embed_dim, dim)
        self.grid = image_size // 14
        self.out_dim = dim

    @property
    def num_patches(self) -> int:
        """Tokens per image K."""
        return self.grid * self.grid

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """``images (M, 1, H, W)`` in [0, 1] -> ``(M, K, D)``."""
        rgb = images.expand(-1, 3, -1, -1)
        if self.freeze:
            self.backbone.eval()  # frozen: no dropout/statistics to update, and no autograd graph
            with torch.no_grad():
                feats = self.backbone(rgb)
        else:
            feats = self.backbone(rgb)
        return self.proj(feats)


def _count_registers(path: str | Path) -> int:
    path = Path(path)
    if not path.is_file():
        return 0  # load_dinov2_weights reports the missing file
    try:
        if path.suffix == ".safetensors":
            from safetensors import safe_open

            with safe_open(str(path), "pt") as f:
                return (
                    int(f.get_slice("register_tokens").get_shape()[1]) if "register_tokens" in f.keys() else 0
                )
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception:  # noqa: BLE001 - reported properly by load_dinov2_weights
        return 0
    state = state.get("model", state) if isinstance(state, dict) else {}
    reg = state.get("register_tokens") if isinstance(state, dict) else None
    return int(reg.shape[1]) if reg is not None else 0


def build_patch_encoder(cfg: ModelConfig, pretrained: bool = True) -> nn.Module:
    """The configured image backbone: ``(M, 1, H, W)`` -> ``(M, K, D)``, with ``.num_patches``.

    ``pretrained=False`` skips reading DINOv2 weights (they are about to be loaded from a checkpoint).
    """
    if cfg.image_encoder == "dinov2_vits14":
        return DinoPatchEncoder(
            cfg.dim, cfg.image_size, cfg.dino_weights, cfg.freeze_image_encoder, pretrained
        )
    enc = ConvPatchEncoder(cfg.dim, cfg.image_size, cfg.conv_channels, cfg.conv_res_blocks)
    if cfg.freeze_image_encoder:
        enc.requires_grad_(False)
    return enc


class StepEncoder(nn.Module):
    """Encodes a manual's steps to patch tokens ``(B, S, K, D)``.

    ``step_input="diff"``: each step image is a difference image, encoded once. ``"pair"`` (the
    multi-view variant): each step image is the diagram itself; the image before step 0 is blank;
    step t's tokens are ``Linear([f_{t-1}; f_t])``. Padded steps are never encoded (their tokens
    are zero), so they cannot influence real ones.
    """

    def __init__(self, cfg: ModelConfig, pretrained: bool = True) -> None:
        super().__init__()
        self.backbone = build_patch_encoder(cfg, pretrained)
        self.pair = cfg.step_input == "pair"
        self.fuse = nn.Linear(2 * cfg.dim, cfg.dim) if self.pair else None
        self.dim = cfg.dim

    @property
    def num_patches(self) -> int:
        """Tokens per step K."""
        return self.backbone.num_patches

    def forward(self, images: torch.Tensor, step_mask: torch.Tensor) -> torch.Tensor:
        """``images (B, S, 1, H, W)``, ``step_mask (B, S)`` bool -> tokens ``(B, S, K, D)``."""
        b, s = step_mask.shape
        flat = self.backbone(images[step_mask])
        tokens = flat.new_zeros(b, s, flat.shape[1], flat.shape[2])
        tokens[step_mask] = flat
        if not self.pair:
            return tokens
        blank = self.backbone(images.new_zeros(1, *images.shape[2:]))  # (1, K, D)
        prev = torch.cat([blank.expand(b, 1, -1, -1), tokens[:, :-1]], dim=1)
        fused = self.fuse(torch.cat([prev, tokens], dim=-1))
        return fused * step_mask[:, :, None, None]

    def occupancy(self, images: torch.Tensor, step_mask: torch.Tensor) -> torch.Tensor:
        """``(B, S, K)`` bool: patches whose pixels hold any line (in a multi-view pair: either image's).

        A difference image is mostly empty paper; only the few patches a new part touches say
        anything about it.
        """
        b, s = step_mask.shape
        grid = int(round(self.num_patches**0.5))
        occ = F.adaptive_max_pool2d(images.flatten(0, 1), grid).view(b, s, grid * grid) > 0
        if self.pair:
            occ = occ | torch.cat([torch.zeros_like(occ[:, :1]), occ[:, :-1]], dim=1)
        return occ & step_mask[:, :, None]
