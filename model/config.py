"""Configuration of a Manual-PA run: the network, the data pipeline and both training stages.

A config is one JSON object with the sections ``model``, ``data``, ``order_train`` and
``pose_train`` (see the dataclasses below for every field and its default) plus ``name`` and
``seed``. Shipped configs live in ``model/configs/*.json`` and can be named without the folder or
the extension (``"cpu"``). Unknown keys are rejected so a typo never silently falls back to a default.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from assembly_sim.errors import UserError

CONFIG_DIR = Path(__file__).resolve().parent / "configs"


@dataclass
class ModelConfig:
    """The network.

    Attributes:
        dim: feature width D shared by parts, steps and the decoder.
        layers, heads, mlp_ratio, dropout: transformer decoder shape.
        pointnet_channels: widths of the PointNet's 1D convolutions after the 3 input channels.
        order_size_features: the order model also compares exact sizes: each part's canonical
            box extents (over all its points) and the box of each difference image's lines.
            Near-identical parts (a cabinet's top and its 2 cm narrower bottom) differ by less
            than a max-pool of sampled points or of 8-pixel patches resolves.
        image_encoder: ``"conv"`` (small patch CNN trained from scratch) or ``"dinov2_vits14"``.
        image_size: side of the square step images fed to the encoder (multiple of 16 for
            ``conv``, of 14 for DINOv2).
        conv_channels: widths of the patch CNN's stages (each halves the resolution).
        conv_res_blocks: residual blocks after each stage but the first.
        dino_weights: local DINOv2 ViT-S/14 weights file (``.pth`` state dict or ``.safetensors``).
        freeze_image_encoder: keep the image backbone fixed (the projection to D still trains).
        conditioning: ``"manual"`` (every step) or ``"final"`` (only the finished shape's image,
            the Image-PA-like baseline).
        step_input: ``"diff"`` (difference images of consecutive steps) or ``"pair"`` (the
            multi-view variant: consecutive step images encoded separately, features concatenated).
        multi_part: steps add whole groups of equivalent parts (similarity is groups x steps).
        use_pe: sinusoidal step encodings on steps and parts (False: the "w/o order" baseline).
        rope: rotary position embedding in the part self-attention (positions = steps).
        step_attention_bias: initial value of a learned per-head bonus added to the cross-attention
            logits of the tokens of each part's own step (0: none, as the paper, whose guidance
            is only the added encodings); a few units make training from scratch much faster.
        pe_temperature: tau_p of the sinusoidal encoding.
        instance_encoding: add a learned embedding of each part's index inside its group, so
            identical parts can be told apart without order (Image-PA's instance encoding).
        drop_empty_patches: the decoder cross-attends only to patch tokens whose pixels hold a
            line (about 15% of a difference image); blank paper tells nothing about a part and
            costs most of the attention work. False attends to all N*K tokens as the paper.
        max_parts: the most parts (and steps) an input may have.
        order_model: train and use the permutation-learning model.
        order_temperature: tau of the order similarity and InfoNCE loss.
        order_normalize: L2-normalise part and step features first (cosine similarity).
        sinkhorn_iters: Sinkhorn normalisation iterations before Hungarian matching (0: none).
    """

    dim: int = 192
    layers: int = 4
    heads: int = 4
    mlp_ratio: float = 4.0
    dropout: float = 0.0
    pointnet_channels: list[int] = field(default_factory=lambda: [64, 64, 64, 128, 1024])
    order_size_features: bool = False
    image_encoder: str = "conv"
    image_size: int = 112
    conv_channels: list[int] = field(default_factory=lambda: [32, 64, 128])
    conv_res_blocks: int = 1
    dino_weights: str | None = None
    freeze_image_encoder: bool = False
    conditioning: str = "manual"
    step_input: str = "diff"
    multi_part: bool = False
    use_pe: bool = True
    rope: bool = True
    step_attention_bias: float = 0.0
    pe_temperature: float = 10000.0
    instance_encoding: bool = False
    drop_empty_patches: bool = False
    max_parts: int = 20
    order_model: bool = True
    order_temperature: float = 0.75
    order_normalize: bool = False
    sinkhorn_iters: int = 0


@dataclass
class DataConfig:
    """Inputs.

    Attributes:
        views: which rendered manual to read: ``"single"`` (every step from view 0) or
            ``"multi"`` (random cube views, as ``assembly-sim render --views multi``).
        encoder_points: points per part fed to the PointNet: a random subset of the 1000 while
            training, the first ones at inference (the datasets store points in farthest-point
            order, so a prefix is itself an even covering; max-pooling sees as many points as in
            training).
        loss_points: points per part used by the per-part losses (random subset).
        shape_loss_points: points per part in the whole-shape chamfer loss.
        val_points: points per part in the validation metrics while training (the first ones;
            ``assembly-sim evaluate`` always uses all of them).
        val_fraction: share of the training folder held out for validation.
        max_val: cap on the number of validation assemblies.
        num_workers: DataLoader worker processes.
        memory_cache: keep every loaded sample in memory after its first use (epochs after the
            first then read nothing from disk).
    """

    views: str = "single"
    encoder_points: int = 256
    loss_points: int = 256
    shape_loss_points: int = 128
    val_points: int = 256
    val_fraction: float = 0.1
    max_val: int = 200
    num_workers: int = 0
    memory_cache: bool = True


@dataclass
class TrainConfig:
    """One training stage (AdamW, warm-up then cosine or step decay, gradient clipping).

    Attributes:
        epochs, batch_size, lr, weight_decay, grad_clip: the usual.
        schedule: ``"cosine"`` or ``"step"`` (multiply by ``gamma`` every ``step_size`` epochs).
        warmup_epochs: linear warm-up length (fractional epochs allowed).
        val_every: validate every this many epochs (and always after the last).
        order_source: pose stage only; which step each part gets while training: ``"gt"`` or
            ``"predicted"`` (by the trained order model, as the paper's two-stage training).
        loss_weights: pose stage only; lambda_T, lambda_C, lambda_E, lambda_S.
        step_matching: pose stage only; inside an equivalence group pair each part first with
            the ground-truth part drawn at the step it was told (then by distance), so it learns
            to go where its own step diagram shows it. False: distance-only matching (the paper).
    """

    epochs: int = 20
    batch_size: int = 16
    lr: float = 3e-4
    weight_decay: float = 1e-4
    grad_clip: float = 1.0
    schedule: str = "cosine"
    warmup_epochs: float = 1.0
    step_size: int = 5
    gamma: float = 0.9
    val_every: int = 1
    order_source: str = "predicted"
    step_matching: bool = False
    loss_weights: dict[str, float] = field(
        default_factory=lambda: {"trans": 1.0, "rot_cd": 20.0, "rot_l2": 1.0, "shape_cd": 20.0}
    )


@dataclass
class RunConfig:
    """A whole run: network, data and the two stages."""

    name: str = "custom"
    seed: int = 0
    model: ModelConfig = field(default_factory=ModelConfig)
    data: DataConfig = field(default_factory=DataConfig)
    order_train: TrainConfig = field(default_factory=TrainConfig)
    pose_train: TrainConfig = field(default_factory=TrainConfig)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready nested dict."""
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        """Canonical JSON text (sorted keys), used to compare configs."""
        return json.dumps(self.to_dict(), sort_keys=True)

    @property
    def uses_order(self) -> bool:
        """Whether this run has an order stage (manual conditioning with positional guidance)."""
        m = self.model
        return m.order_model and m.use_pe and m.conditioning == "manual"


_SECTIONS = {"model": ModelConfig, "data": DataConfig, "order_train": TrainConfig, "pose_train": TrainConfig}
_CHOICES = {
    ("model", "image_encoder"): ("conv", "dinov2_vits14"),
    ("model", "conditioning"): ("manual", "final"),
    ("model", "step_input"): ("diff", "pair"),
    ("data", "views"): ("single", "multi"),
    ("order_train", "schedule"): ("cosine", "step"),
    ("pose_train", "schedule"): ("cosine", "step"),
    ("order_train", "order_source"): ("gt", "predicted"),
    ("pose_train", "order_source"): ("gt", "predicted"),
}


def _build(cls: type, values: dict[str, Any], where: str, source: str) -> Any:
    if not isinstance(values, dict):
        raise UserError(f"section '{where}' must be a JSON object", source)
    known = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise UserError(f"unknown key(s) in '{where}': {', '.join(unknown)}", source)
    defaults = cls()
    for key, value in values.items():
        expected = getattr(defaults, key)
        if not _same_kind(value, expected):
            raise UserError(f"{where}.{key} must be {type(expected).__name__}, got {value!r}", source)
        if isinstance(expected, float) and isinstance(value, int):
            values = {**values, key: float(value)}
    return cls(**values)


def _same_kind(value: Any, expected: Any) -> bool:
    """Whether a JSON value fits a field whose default is ``expected`` (None defaults take str)."""
    if expected is None:
        return value is None or isinstance(value, str)
    if isinstance(expected, bool) or isinstance(value, bool):
        return isinstance(value, bool) and isinstance(expected, bool)
    if isinstance(expected, float):
        return isinstance(value, (int, float))
    return isinstance(value, type(expected))


def config_from_dict(data: dict[str, Any], source: str = "<config>") -> RunConfig:
    """Build and validate a :class:`RunConfig` from a nested dict; problems raise :class:`UserError`."""
    if not isinstance(data, dict):
        raise UserError("config must be a JSON object", source)
    unknown = sorted(set(data) - {"name", "seed", *_SECTIONS})
    if unknown:
        raise UserError(f"unknown top-level key(s): {', '.join(unknown)}", source)
    sections = {k: _build(cls, data.get(k, {}), k, source) for k, cls in _SECTIONS.items()}
    try:
        cfg = RunConfig(name=str(data.get("name", "custom")), seed=int(data.get("seed", 0)), **sections)
    except (TypeError, ValueError) as err:
        raise UserError(f"bad value ({err})", source) from None
    validate_config(cfg, source)
    return cfg


def validate_config(cfg: RunConfig, source: str = "<config>") -> None:
    """Raise :class:`UserError` on inconsistent or out-of-range settings."""
    for (section, key), choices in _CHOICES.items():
        value = getattr(getattr(cfg, section), key)
        if value not in choices:
            raise UserError(f"{section}.{key} must be one of {', '.join(choices)}, got {value!r}", source)
    m = cfg.model
    if m.dim <= 0 or m.heads <= 0 or m.dim % m.heads:
        raise UserError(f"model.dim ({m.dim}) must be a positive multiple of model.heads ({m.heads})", source)
    if m.rope and (m.dim // m.heads) % 2:
        raise UserError("RoPE needs an even head width (model.dim / model.heads)", source)
    if m.layers < 1 or m.max_parts < 1:
        raise UserError("model.layers and model.max_parts must be at least 1", source)
    patch = 14 if m.image_encoder == "dinov2_vits14" else 2 ** (len(m.conv_channels) + 1)
    if m.image_size <= 0 or m.image_size % patch:
        raise UserError(f"model.image_size ({m.image_size}) must be a positive multiple of {patch}", source)
    if m.conditioning == "final" and (m.step_input != "diff" or m.multi_part):
        raise UserError("final-image conditioning takes no step_input 'pair' nor multi_part", source)
    if m.order_temperature <= 0 or m.pe_temperature <= 0:
        raise UserError("temperatures must be positive", source)
    d = cfg.data
    if min(d.encoder_points, d.loss_points, d.shape_loss_points, d.val_points) < 1:
        raise UserError("data point counts must be at least 1", source)
    if not 0.0 <= d.val_fraction < 1.0:
        raise UserError("data.val_fraction must be in [0, 1)", source)
    for name in ("order_train", "pose_train"):
        t = getattr(cfg, name)
        if t.epochs < 0 or t.batch_size < 1 or t.lr <= 0 or t.val_every < 1:
            raise UserError(f"{name}: epochs >= 0, batch_size >= 1, lr > 0, val_every >= 1 required", source)
    missing = {"trans", "rot_cd", "rot_l2", "shape_cd"} - set(cfg.pose_train.loss_weights)
    if missing:
        raise UserError(f"pose_train.loss_weights lacks {', '.join(sorted(missing))}", source)
    if cfg.pose_train.order_source == "predicted" and not cfg.uses_order:
        cfg.pose_train.order_source = "gt"  # nothing to predict from; the steps only feed PE anyway


def resolve_config_path(name_or_path: str | Path) -> Path:
    """A config file path, or the shipped config of that name (``"cpu"`` -> ``model/configs/cpu.json``)."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    shipped = CONFIG_DIR / f"{name_or_path}.json"
    if shipped.is_file():
        return shipped
    names = ", ".join(sorted(p.stem for p in CONFIG_DIR.glob("*.json")))
    raise UserError(f"config not found (shipped configs: {names})", path)


def load_config(name_or_path: str | Path, overrides: list[str] | None = None) -> RunConfig:
    """Read a config file (or a shipped config by name) and apply ``section.key=value`` overrides."""
    path = resolve_config_path(name_or_path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise UserError(f"malformed JSON ({err})", path) from None
    for item in overrides or []:
        apply_override(data, item, str(path))
    return config_from_dict(data, str(path))


def apply_override(data: dict[str, Any], item: str, source: str = "<override>") -> None:
    """Set ``data[section][key]`` from ``"section.key=value"`` (value parsed as JSON, else a string)."""
    if "=" not in item:
        raise UserError(f"override {item!r} is not of the form section.key=value", source)
    dotted, raw = item.split("=", 1)
    keys = dotted.strip().split(".")
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    node = data
    for k in keys[:-1]:
        node = node.setdefault(k, {})
        if not isinstance(node, dict):
            raise UserError(f"override {item!r}: {k} is not a section", source)
    node[keys[-1]] = value
