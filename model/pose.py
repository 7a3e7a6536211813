"""Manual-guided part pose estimation (the paper's Sec. 3.4).

- :func:`sinusoidal_encoding`: ``phi(x)`` with ``phi_2i = sin(x / tau^(2i/d))``, ``phi_2i+1 = cos``;
  steps get ``phi(step index)``, parts ``phi(their predicted, in training ground-truth, step)``,
  added to the features before the decoder.
- :class:`DecoderLayer`: part self-attention with RoPE (positions = each part's step) -> cross-
  attention from parts to all steps' patch tokens (N*K tokens, padding masked) -> MLP. Optional
  (``step_attention_bias``): a learned per-head bonus on the cross-attention logits of the
  tokens of each part's own step, the paper's "each step diagram receives a higher attention
  score for its corresponding part" made explicit from the first iteration; it stays soft (a
  wrong predicted step can be overruled by content) and is learned.
- :class:`PoseModel`: PointNet + step encoder + L decoder layers + pose head predicting a
  translation and a unit quaternion (wxyz) whose bias starts at the identity (1, 0, 0, 0).

Without positional guidance (``use_pe=False``, the "w/o order" baseline) no step information
enters the model: the decoder is then permutation-equivariant in the parts.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from model.config import ModelConfig
from model.encoders import PointNetEncoder, StepEncoder
from model.order import encode_parts


def sinusoidal_encoding(positions: torch.Tensor, dim: int, temperature: float = 10000.0) -> torch.Tensor:
    """Sinusoidal encodings ``(..., dim)`` of integer or real ``positions (...)``."""
    half = dim // 2
    freq = temperature ** (-torch.arange(half, device=positions.device, dtype=torch.float32) * 2.0 / dim)
    angle = positions.to(torch.float32)[..., None] * freq
    out = torch.zeros(*positions.shape, dim, device=positions.device)
    out[..., 0 : 2 * half : 2] = torch.sin(angle)
    out[..., 1 : 2 * half : 2] = torch.cos(angle)
    return out


def rope_tables(
    positions: torch.Tensor, head_dim: int, base: float = 10000.0
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(cos, sin)`` tables ``(B, 1, N, head_dim/2)`` for RoPE at ``positions (B, N)``."""
    half = head_dim // 2
    freq = base ** (-torch.arange(half, device=positions.device, dtype=torch.float32) / half)
    angle = positions.to(torch.float32)[:, None, :, None] * freq
    return torch.cos(angle), torch.sin(angle)


def apply_rope(x: torch.Tensor, cos: torch.Tensor, sin: torch.Tensor) -> torch.Tensor:
    """Rotate feature pairs ``(x_i, x_{i+h/2})`` of ``x (B, H, N, h)`` by the position angles."""
    half = x.shape[-1] // 2
    x1, x2 = x[..., :half], x[..., half:]
    return torch.cat([x1 * cos - x2 * sin, x2 * cos + x1 * sin], dim=-1)


class DecoderLayer(nn.Module):
    """Pre-norm transformer decoder layer: RoPE self-attention, cross-attention, MLP."""

    def __init__(
        self, dim: int, heads: int, mlp_ratio: float = 4.0, dropout: float = 0.0, step_bias: float = 0.0
    ) -> None:
        super().__init__()
        self.heads = heads
        # Learned per-head bonus on the cross-attention logits of tokens from the part's own step.
        self.step_bias = nn.Parameter(torch.full((heads,), float(step_bias))) if step_bias else None
        self.dropout = dropout
        self.norm1 = nn.LayerNorm(dim)
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj1 = nn.Linear(dim, dim)
        self.norm2 = nn.LayerNorm(dim)
        self.q = nn.Linear(dim, dim)
        self.kv = nn.Linear(dim, 2 * dim)
        self.proj2 = nn.Linear(dim, dim)
        self.norm3 = nn.LayerNorm(dim)
        with torch.no_grad():
            # Cross-attention queries and keys start near the identity: the step encoding a part
            # carries then meets the same encoding on its step's tokens, so each part attends to
            # its own step diagram from the first iteration instead of having to discover it.
            eye = torch.eye(dim)
            self.q.weight.copy_(eye + 0.02 * torch.randn(dim, dim))
            self.kv.weight[:dim].copy_(eye + 0.02 * torch.randn(dim, dim))
            self.q.bias.zero_()
            self.kv.bias[:dim].zero_()
        hidden = int(dim * mlp_ratio)
        self.mlp = nn.Sequential(
            nn.Linear(dim, hidden), nn.GELU(), nn.Dropout(dropout), nn.Linear(hidden, dim)
        )

    def _split(self, x: torch.Tensor) -> torch.Tensor:
        b, n, d = x.shape
        return x.view(b, n, self.heads, d // self.heads).transpose(1, 2)

    def _merge(self, x: torch.Tensor) -> torch.Tensor:
        b, h, n, dh = x.shape
        return x.transpose(1, 2).reshape(b, n, h * dh)

    def forward(
        self,
        x: torch.Tensor,
        part_mask: torch.Tensor,
        memory: torch.Tensor,
        memory_mask: torch.Tensor,
        rope: tuple[torch.Tensor, torch.Tensor] | None = None,
        same_step: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """``x (B, N, D)`` parts, ``memory (B, T, D)`` step tokens; masks are True where real.

        ``same_step (B, N, T)`` bool marks the tokens of each part's own step (for the step bias).
        """
        p = self.dropout if self.training else 0.0
        q, k, v = self.qkv(self.norm1(x)).chunk(3, dim=-1)
        q, k, v = self._split(q), self._split(k), self._split(v)
        if rope is not None:
            q, k = apply_rope(q, *rope), apply_rope(k, *rope)
        att = F.scaled_dot_product_attention(q, k, v, attn_mask=part_mask[:, None, None, :], dropout_p=p)
        x = x + self.proj1(self._merge(att))
        q = self._split(self.q(self.norm2(x)))
        k, v = self.kv(memory).chunk(2, dim=-1)
        mask: torch.Tensor = memory_mask[:, None, None, :]
        if self.step_bias is not None and same_step is not None:
            bias = same_step[:, None].to(q.dtype) * self.step_bias.view(1, -1, 1, 1)
            mask = bias.masked_fill(~mask, float("-inf"))
        att = F.scaled_dot_product_attention(q, self._split(k), self._split(v), attn_mask=mask, dropout_p=p)
        x = x + self.proj2(self._merge(att))
        return x + self.mlp(self.norm3(x))


class PoseHead(nn.Module):
    """MLP to 7 numbers: translation and a normalised quaternion starting at the identity."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.hidden = nn.Linear(dim, dim)
        self.out = nn.Linear(dim, 7)
        with torch.no_grad():
            self.out.weight.mul_(0.1)  # start close to the identity pose for every part
            self.out.bias.copy_(torch.tensor([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(..., D)`` -> poses ``(..., 7)`` = ``[t, q/|q|]`` (wxyz)."""
        y = self.out(F.relu(self.hidden(x)))
        quat = F.normalize(y[..., 3:], dim=-1, eps=1e-8)
        return torch.cat([y[..., :3], quat], dim=-1)


@dataclass
class PoseEncoding:
    """The pose network's encoded inputs (:meth:`PoseModel.encode`).

    Attributes:
        parts: ``(B, N, D)`` part features.
        tokens: ``(B, S, K, D)`` the steps' patch tokens.
        keep: ``(B, S, K)`` bool, the patches holding a line (None unless empty patches are dropped).
    """

    parts: torch.Tensor
    tokens: torch.Tensor
    keep: torch.Tensor | None

    def expand(self, b: int) -> PoseEncoding:
        """This one-assembly encoding (``B = 1``) repeated ``b`` times (no copy)."""
        return PoseEncoding(*(None if t is None else t.expand(b, *t.shape[1:])
                              for t in (self.parts, self.tokens, self.keep)))


class PoseModel(nn.Module):
    """Manual-PA's pose network: parts attend to themselves and to the steps' patch tokens."""

    def __init__(self, cfg: ModelConfig, pretrained: bool = True) -> None:
        super().__init__()
        self.cfg = cfg
        self.part_encoder = PointNetEncoder(cfg.dim, cfg.pointnet_channels)
        self.step_encoder = StepEncoder(cfg, pretrained)
        self.instance = nn.Embedding(cfg.max_parts, cfg.dim) if cfg.instance_encoding else None
        self.memory_norm = nn.LayerNorm(cfg.dim)
        self.layers = nn.ModuleList(
            DecoderLayer(
                cfg.dim, cfg.heads, cfg.mlp_ratio, cfg.dropout, cfg.step_attention_bias if cfg.use_pe else 0.0
            )
            for _ in range(cfg.layers)
        )
        self.norm = nn.LayerNorm(cfg.dim)
        self.head = PoseHead(cfg.dim)

    def forward(
        self,
        points: torch.Tensor,
        part_mask: torch.Tensor,
        images: torch.Tensor,
        step_mask: torch.Tensor,
        part_steps: torch.Tensor | None = None,
        instance: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Predict poses ``(B, N, 7)`` (padded parts get a pose too; ignore it).

        Args:
            points: ``(B, N, P, 3)`` canonical part points; ``part_mask (B, N)`` real parts.
            images: ``(B, S, 1, H, W)`` step images in [0, 1]; ``step_mask (B, S)`` real steps.
            part_steps: ``(B, N)`` step of each part (needed when ``use_pe``).
            instance: ``(B, N)`` index of each part inside its group (needed with instance encoding).
        """
        return self.decode(self.encode(points, part_mask, images, step_mask), part_mask, step_mask,
                           part_steps, instance)

    def encode(self, points: torch.Tensor, part_mask: torch.Tensor, images: torch.Tensor,
               step_mask: torch.Tensor) -> PoseEncoding:
        """The encoders' half of :meth:`forward` (same arguments): what does not depend on the
        steps given to the parts, so several step assignments can share it (``model.drawn_order``)."""
        keep = self.step_encoder.occupancy(images, step_mask) if self.cfg.drop_empty_patches else None
        return PoseEncoding(encode_parts(self.part_encoder, points, part_mask),
                            self.step_encoder(images, step_mask), keep)

    def decode(self, encoding: PoseEncoding, part_mask: torch.Tensor, step_mask: torch.Tensor,
               part_steps: torch.Tensor | None = None, instance: torch.Tensor | None = None) -> torch.Tensor:
        """The decoder's half of :meth:`forward`: poses ``(B, N, 7)`` from ``encoding`` (batch
        ``B``) and the other arguments of :meth:`forward`."""
        cfg = self.cfg
        x, tokens = encoding.parts, encoding.tokens
        b, s, k, d = tokens.shape
        rope = None
        if cfg.use_pe:
            if part_steps is None:
                raise ValueError("this model uses positional encodings: part_steps are required")
            steps = part_steps.clamp_min(0)
            x = x + sinusoidal_encoding(steps, d, cfg.pe_temperature) * part_mask[..., None]
            step_pe = sinusoidal_encoding(torch.arange(s, device=tokens.device), d, cfg.pe_temperature)
            tokens = tokens + step_pe[None, :, None, :]
            if cfg.rope:
                rope = rope_tables(steps, d // cfg.heads)
        if self.instance is not None:
            if instance is None:
                raise ValueError("this model uses instance encodings: instance indices are required")
            x = x + self.instance(instance.clamp(0, cfg.max_parts - 1)) * part_mask[..., None]
        memory = self.memory_norm(tokens.reshape(b, s * k, d))
        memory_mask = step_mask[:, :, None].expand(b, s, k).reshape(b, s * k)
        token_step = torch.arange(s, device=tokens.device).repeat_interleave(k).expand(b, s * k)
        if cfg.drop_empty_patches:
            memory, memory_mask, index = keep_tokens(memory, encoding.keep.reshape(b, s * k))
            token_step = torch.gather(token_step, 1, index)
        same_step = None
        if cfg.use_pe and cfg.step_attention_bias:
            same_step = part_steps[:, :, None] == token_step[:, None, :]
        for layer in self.layers:
            x = layer(x, part_mask, memory, memory_mask, rope, same_step)
        return self.head(self.norm(x))


def keep_tokens(memory: torch.Tensor, keep: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Pack the kept tokens of each row to the front.

    ``(B, T, D)``, ``(B, T)`` -> ``(B, T', D)`` tokens, ``(B, T')`` mask and ``(B, T')`` source index.
    ``T'`` is the largest kept count in the batch; a row that keeps nothing keeps its first token,
    so attention always has a key.
    """
    keep = keep.clone()
    keep[keep.sum(1) == 0, 0] = True
    t = int(keep.sum(1).max())
    order = torch.argsort((~keep).to(torch.int8), dim=1, stable=True)[:, :t]
    packed = torch.gather(memory, 1, order[..., None].expand(-1, -1, memory.shape[-1]))
    return packed, torch.gather(keep, 1, order), order


def count_parameters(module: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)
