"""The contact graph: which parts touch which, and which touch the ground.

Two parts are in contact when some hull of one is within 0.005 of some hull of the other (FCL
signed distance, so overlapping parts are in contact too). The ground is the plane z = 0: a part
touches it when its lowest hull vertex is at z <= 0.005 (a part sunk below the floor touches it
as well). ``connected``: the parts form one component; ``rooted``: every part reaches the ground
through the graph.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from assembly_sim.physics.proximity import DEFAULT_MARGIN, Proximity, proximity
from assembly_sim.physics.shape import Hull, part_shapes

CONTACT_DISTANCE = DEFAULT_MARGIN
GROUND_DISTANCE = 0.005


@dataclass
class ContactGraph:
    """Contacts between the parts and with the ground.

    Attributes:
        indices: the parts in the graph (sorted).
        edges: part pairs ``(i, j)``, ``i < j``, in contact.
        ground: parts touching the ground.
        components: connected components of the parts (ground excluded), each sorted.
    """

    indices: list[int]
    edges: list[tuple[int, int]]
    ground: list[int]
    components: list[list[int]]

    @property
    def connected(self) -> bool:
        """True when the parts form a single component (an empty graph counts as connected)."""
        return len(self.components) <= 1

    @property
    def unrooted(self) -> list[int]:
        """Parts with no path to the ground."""
        grounded = set(self.ground)
        return sorted(k for comp in self.components if not grounded.intersection(comp) for k in comp)

    @property
    def rooted(self) -> bool:
        """True when every part is connected to the ground through the graph."""
        return not self.unrooted


def components(nodes: list[int], edges: list[tuple[int, int]]) -> list[list[int]]:
    """Connected components (union-find), each sorted, ordered by their smallest node."""
    parent = {k: k for k in nodes}

    def find(k: int) -> int:
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    for i, j in edges:
        ri, rj = find(i), find(j)
        if ri != rj:
            parent[max(ri, rj)] = min(ri, rj)
    groups: dict[int, list[int]] = {}
    for k in nodes:
        groups.setdefault(find(k), []).append(k)
    return sorted((sorted(g) for g in groups.values()), key=lambda g: g[0])


def graph_from_proximity(
    prox: Proximity, distance: float = CONTACT_DISTANCE, ground_distance: float = GROUND_DISTANCE
) -> ContactGraph:
    """:class:`ContactGraph` from an already computed :class:`Proximity` query (margin >= distance)."""
    if prox.margin < distance:
        raise ValueError(f"proximity margin {prox.margin} is below the contact distance {distance}")
    edges = sorted(pair for pair in prox.hull_pairs if prox.min_distance(*pair) <= distance)
    ground = [i for i in prox.indices if prox.lowest_z[i] <= ground_distance]
    return ContactGraph(list(prox.indices), edges, ground, components(list(prox.indices), edges))


def contact_graph(
    hulls_per_part: list[list[Hull]],
    poses: np.ndarray,
    indices: list[int] | np.ndarray | None = None,
    distance: float = CONTACT_DISTANCE,
    ground_distance: float = GROUND_DISTANCE,
) -> ContactGraph:
    """Contact graph of the posed parts.

    Args:
        hulls_per_part: per part its convex hulls in the canonical frame.
        poses: ``(N, 7)`` world poses (wxyz).
        indices: parts to include (default all).
        distance: hull distance below which two parts are in contact.
        ground_distance: height of a part's lowest point below which it touches the ground.
    """
    prox = proximity(part_shapes(hulls_per_part), poses, indices, margin=max(distance, DEFAULT_MARGIN))
    return graph_from_proximity(prox, distance, ground_distance)
