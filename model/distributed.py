"""Process-group setup for training under ``torchrun`` (DistributedDataParallel), and the loaders.

A run not launched by torchrun is a single process (:class:`Dist` with ``world == 1``). Under
torchrun every process joins the group (NCCL on GPUs, gloo on CPU), trains on its share of each
epoch (:class:`~torch.utils.data.distributed.DistributedSampler`), and rank 0 alone writes files.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch

from model.data import AssemblyDataset, collate


@dataclass
class Dist:
    """Process-group facts (a single process when not launched by torchrun)."""

    rank: int = 0
    world: int = 1
    local_rank: int = 0

    @property
    def main(self) -> bool:
        """Whether this process writes files and shows progress."""
        return self.rank == 0

    def barrier(self) -> None:
        """Wait for every process (no-op when alone)."""
        if self.world > 1:
            torch.distributed.barrier()


def init_distributed(device: str | None) -> tuple[Dist, torch.device]:
    """Join the process group when ``WORLD_SIZE > 1`` and pick this process's device."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    use_cuda = (device or ("cuda" if torch.cuda.is_available() else "cpu")).startswith("cuda")
    if world > 1:
        rank, local = int(os.environ["RANK"]), int(os.environ.get("LOCAL_RANK", "0"))
        if not torch.distributed.is_initialized():
            torch.distributed.init_process_group(backend="nccl" if use_cuda else "gloo")
        dist = Dist(rank, world, local)
    else:
        dist = Dist()
    if use_cuda:
        torch.cuda.set_device(dist.local_rank)
        return dist, torch.device("cuda", dist.local_rank)
    return dist, torch.device(device or "cpu")


def epoch_loader(
    ds: AssemblyDataset, batch_size: int, shuffle: bool, seed: int, epoch: int, dist: Dist, num_workers: int
) -> torch.utils.data.DataLoader:
    """The batches of one epoch: this process's share, shuffled by ``(seed, epoch)`` when asked."""
    sampler = None
    gen = None
    if dist.world > 1:
        sampler = torch.utils.data.distributed.DistributedSampler(
            ds, num_replicas=dist.world, rank=dist.rank, shuffle=shuffle, seed=seed, drop_last=False
        )
        sampler.set_epoch(epoch)
    elif shuffle:
        gen = torch.Generator().manual_seed(seed * 7907 + epoch)
    return torch.utils.data.DataLoader(
        ds,
        batch_size=batch_size,
        shuffle=shuffle and sampler is None,
        sampler=sampler,
        generator=gen,
        collate_fn=collate,
        num_workers=num_workers,
        drop_last=False,
    )
