"""Where an env's furniture comes from: a list in memory, a dataset folder, or the procedural generator.

Each source is a finite, indexed collection of assemblies (a procedural source is the seed range
of one or more categories), so an episode is chosen by an index drawn from the env's seeded RNG
and any episode can be replayed with ``reset(options={"index": k})`` or ``{"assembly_id": id}``.
Sources are plain picklable objects: a vector env's workers each hold a copy.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from pathlib import Path

from assembly_sim.assembly import Assembly


class AssemblySource:
    """An indexed collection of assemblies with a small in-process cache."""

    def __init__(self, cache_size: int = 64) -> None:
        self._cache: OrderedDict[int, Assembly] = OrderedDict()
        self._cache_size = cache_size

    def __len__(self) -> int:
        raise NotImplementedError

    def _load(self, index: int) -> Assembly:
        raise NotImplementedError

    def id_of(self, index: int) -> str:
        """Assembly id of entry ``index`` (cheap: does not build the assembly)."""
        raise NotImplementedError

    def index_of(self, assembly_id: str) -> int:
        """Index of the assembly called ``assembly_id``; ``KeyError`` if there is none."""
        for k in range(len(self)):
            if self.id_of(k) == assembly_id:
                return k
        raise KeyError(assembly_id)

    def __getitem__(self, index: int) -> Assembly:
        if not 0 <= index < len(self):
            raise IndexError(f"assembly index {index} out of range 0..{len(self) - 1}")
        if index in self._cache:
            self._cache.move_to_end(index)
            return self._cache[index]
        asm = self._load(index)
        self._cache[index] = asm
        if len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return asm


class ListSource(AssemblySource):
    """Assemblies given directly (tests, notebooks, an agent's own set)."""

    def __init__(self, assemblies: Sequence[Assembly]) -> None:
        super().__init__(cache_size=0)
        if len(assemblies) == 0:
            raise ValueError("no assemblies given")
        self.assemblies = list(assemblies)

    def __len__(self) -> int:
        return len(self.assemblies)

    def __getitem__(self, index: int) -> Assembly:
        return self.assemblies[index]

    def id_of(self, index: int) -> str:
        return self.assemblies[index].id


class DatasetSource(AssemblySource):
    """The assemblies of a dataset folder (:func:`assembly_sim.datasets.opener.load_dataset`)."""

    def __init__(self, root: str | Path, cache_size: int = 64) -> None:
        super().__init__(cache_size)
        from assembly_sim.datasets.opener import load_dataset

        self.root = str(root)
        self._dataset = load_dataset(root)
        self._ids = list(self._dataset.ids)
        if not self._ids:
            raise ValueError(f"{root}: dataset has no assemblies")

    def __len__(self) -> int:
        return len(self._ids)

    def _load(self, index: int) -> Assembly:
        return self._dataset[index]

    def id_of(self, index: int) -> str:
        return self._ids[index]


class ProceduralSource(AssemblySource):
    """Procedural furniture: ``categories`` x ``range(*seeds)``, generated on first use."""

    def __init__(
        self,
        category: str = "chair",
        seeds: tuple[int, int] = (0, 1000),
        max_parts: int = 20,
        cache_size: int = 64,
    ) -> None:
        super().__init__(cache_size)
        from assembly_sim.datasets.procedural import CATEGORIES

        if category == "all":
            self.categories = list(CATEGORIES)
        elif category in CATEGORIES:
            self.categories = [category]
        else:
            raise ValueError(f"unknown category {category!r}; expected one of {list(CATEGORIES)} or 'all'")
        lo, hi = int(seeds[0]), int(seeds[1])
        if hi <= lo:
            raise ValueError(f"empty seed range [{lo}, {hi})")
        self.seeds = (lo, hi)
        self.max_parts = max_parts

    def __len__(self) -> int:
        return len(self.categories) * (self.seeds[1] - self.seeds[0])

    def key(self, index: int) -> tuple[str, int]:
        """``(category, seed)`` of entry ``index``."""
        span = self.seeds[1] - self.seeds[0]
        return self.categories[index // span], self.seeds[0] + index % span

    def _load(self, index: int) -> Assembly:
        from assembly_sim.datasets.procedural import generate

        category, seed = self.key(index)
        return generate(category, seed, max_parts=self.max_parts)

    def id_of(self, index: int) -> str:
        # The generator's id scheme: "<category>_<seed:06d>" (no geometry needs building).
        category, seed = self.key(index)
        return f"{category}_{seed:06d}"
