"""The training stages of Manual-PA, defined once: every module names a stage by :class:`Stage`.

A run trains up to two networks, one per stage, in this order: ``order`` (the permutation-
learning model) and ``pose`` (the pose model, fed the order model's steps). A stage's name is
also its config section prefix (``order_train``, ``pose_train``), its run-folder subfolder
(``RUN/order/``) and its tensor prefix in a model checkpoint (``order.*``).
"""

from __future__ import annotations

from enum import StrEnum

from assembly_sim.errors import UserError
from model.config import RunConfig, TrainConfig


class Stage(StrEnum):
    """One training stage (a ``str``: ``Stage.POSE == "pose"``), in training order."""

    ORDER = "order"
    POSE = "pose"

    @property
    def salt(self) -> int:
        """A per-stage constant mixed into the epoch seeds (fixed: changing it changes every run)."""
        return _SALT[self]

    def train_config(self, cfg: RunConfig) -> TrainConfig:
        """This stage's training settings (``cfg.order_train`` / ``cfg.pose_train``)."""
        return getattr(cfg, f"{self.value}_train")


_SALT = {Stage.ORDER: 1, Stage.POSE: 2}
STAGES: tuple[Stage, ...] = tuple(Stage)
#: what ``--stage`` accepts besides a stage name: every stage the config has
ALL = "both"


def parse_stages(name: str) -> tuple[Stage, ...]:
    """The stages ``--stage NAME`` selects: one stage by name, or all of them for ``"both"``."""
    if name == ALL:
        return STAGES
    try:
        return (Stage(name),)
    except ValueError:
        choices = ", ".join([*STAGES, ALL])
        raise UserError(f"--stage must be one of {choices}, got {name!r}") from None


def config_stages(cfg: RunConfig) -> tuple[Stage, ...]:
    """The stages a config trains: the order stage only when the run uses order guidance."""
    return tuple(s for s in STAGES if s is not Stage.ORDER or cfg.uses_order)
