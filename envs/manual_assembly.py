"""The two registered envs: manual-guided sequential assembly with the order given or chosen."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from envs import action as A
from envs.base import SequentialAssemblyEnv


class ManualAssemblyEnv(SequentialAssemblyEnv):
    """Assemble a furniture part by part, following its instruction manual.

    ## Description
    An episode is one furniture (procedural, or from a dataset folder) with its step-by-step
    manual rendered as line drawings. The parts are given as canonical point clouds (centred,
    PCA axes, the shape's scale). At every step the agent sees the current step diagram and the
    difference from the previous one, is told which part the manual adds (the manual's order,
    one part per step), and places that part with a 6-DoF pose. After every placement the
    project's physics judge (`assembly_sim.physics.judge.Judge`, the one `assembly-sim evaluate`
    uses) judges the placed parts on their own surfaces: interpenetration, contact, and whether
    they stand by static equilibrium (jointed: joints as strong as their face-contact area, with
    a service load; welded: every contact rigid), each beside the ground truth of the same slots.

    ## Action Space
    `Box(-1, 1, (6,), float32)`, a pose in the world frame (Z up, metres; the assembled shape's
    bounding-box diagonal is 1, it is centred in x, y and rests on z = 0):

    | index | meaning | decoding |
    |-------|---------|----------|
    | 0, 1  | translation x, y | `t = 0.5 * a` (x, y in [-0.5, 0.5]) |
    | 2     | translation z | `t = 0.5 * (a + 1)` (z in [0, 1]) |
    | 3..5  | rotation, axis-angle | `rotvec = pi * a` (radians) |

    The decoded pose moves the part's canonical points: `p_world = R p_canonical + t`. Entries
    outside [-1, 1] are clipped; NaN or infinite entries raise `ValueError`. Use
    `envs.action.pose_to_action` / `action_to_pose` to convert from/to `[tx, ty, tz, qw, qx, qy, qz]`.

    ## Observation Space
    `Dict` of fixed-shape arrays (`M = max_parts`, `K = n_points`, `S = image_size`):

    | key | space | content |
    |-----|-------|---------|
    | `diagram` | `Box(0, 255, (1, S, S), uint8)` | the current step's diagram (when done: the last) |
    | `diagram_diff` | `Box(0, 255, (1, S, S), uint8)` | its difference from the previous diagram |
    | `part_points` | `Box(-1, 1, (M, K, 3), float32)` | canonical points per part (FPS subset), 0-padded |
    | `part_mask` | `Box(0, 1, (M,), float32)` | 1 for the furniture's real parts |
    | `placed` | `Box(0, 1, (M,), float32)` | 1 for parts already placed |
    | `placed_poses` | `Box(-1, 1, (M, 7), float32)` | poses `[t, q_wxyz]` of placed parts, 0 elsewhere |
    | `step` | `Discrete(M + 1)` | number of parts placed so far |
    | `target_part` | `Box(0, 1, (M,), float32)` | one-hot: the part to place now (zeros when done) |

    ## Rewards
    The reward is a weighted sum of named terms, each reported in `info` as `reward_<name>`
    (weighted, so they add up to the reward). `reward_mode="dense"` (per step; in [-3, 1] with
    the default weights):

    | term | value |
    |------|-------|
    | `distance` | `-distance_cost_weight * min(CD / 0.1, 1)` |
    | `correct` | `correct_reward_weight * 1[CD <= 0.01]` |
    | `penetration` | `-penetration_cost_weight * min(new interpenetrating pairs of the part, 2)` |
    | `stability` | `-stability_cost_weight * 1[the placed parts do not stand, their slots do]` |

    `CD` is the squared chamfer distance of the placed part against its matched ground-truth
    slot: equivalent parts (a chair's legs) are interchangeable, so a placement claims the
    closest slot of its group that no earlier placement has claimed. The physics terms read the
    judge's verdict on the placed parts (lowered as a whole onto the floor) and count only what
    the ground truth of the same slots, alone at their ground-truth poses, does not do itself
    (a manual's order can leave a partial ground truth unstable for a step): a pair of the part
    just placed that interpenetrates beyond its slots' own overlap (a dowel in its hole is no
    fault), and placed parts that do not stand (jointed stability; without the jointed mode the
    first of welded, free that runs) while their slots do. A part left hovering or touching by
    an edge does not stand. With `physics=False` both terms are 0. Placing every part exactly
    earns `n_parts` (default weights).
    `reward_mode="sparse"`: one term, `success`: 1 on the last step if every part is within the
    PA threshold, else 0.

    ## Starting State
    A furniture is drawn uniformly from the source with the env's seeded RNG (or named by
    `reset(options={"index": k})` / `{"assembly_id": id}`); no part is placed.

    ## Episode End
    Termination: when every part of the furniture has been placed (`n_parts` steps). There is no
    truncation. `info` after each step holds `part`, `matched_part` (its slot), `part_cd`,
    `correct`, `placed_count`, the reward's terms `reward_<name>` (see Rewards) and, with physics
    on:

    | key | content |
    |-----|---------|
    | `physics_<field>` | each record field of the verdict on the placed parts (see below) |
    | `penetration_depth` | deepest reach between the part just placed and another |
    | `interpenetrating_parts` | parts the part just placed interpenetrates |
    | `new_interpenetrations` | how many of those pairs are new (beyond their slots' own overlap) |
    | `new_unsupported_parts` | placed parts no contact can hold while their slots are held |
    | `new_unstable` | the placed parts do not stand while their slots do |
    | `new_displaced_parts` | `"free"` mode only: parts free settling moves while their slots stay |

    `physics_<field>` are the record fields of `assembly_sim.physics.verdict.Verdict`, as the
    evaluation's results records hold them: `physics_plausible`, `physics_max_penetration_depth`,
    `physics_interpenetrating_pairs`, `physics_new_interpenetrating_pairs`, `physics_connected`,
    `physics_rooted`, `physics_jointed_stable`, `physics_joint_utilisation`,
    `physics_unsupported_parts`, `physics_welded_stable`, `physics_free_stable`, ... (part
    indices; `None` for a mode not run; a new field of the verdict appears here by itself).

    The last step adds `is_success` and `episode` with the episode's `pa`, `sr`, `kt`,
    `part_cd` (official Hungarian matching) and, with physics on, `physics`: the record of the
    final verdict (the whole assembly), `stable` (it stands, as the `stability` term reads it),
    `gt` (the ground truth's record beside it), `new_unsupported_parts`, `new_unstable`, and
    `steps_unstable` /
    `steps_with_new_interpenetrations` (steps whose placement was newly unstable / newly
    interpenetrating).

    ## Arguments
    ```python
    import gymnasium as gym
    import envs  # registers the ids
    env = gym.make("assembly_sim/ManualAssembly-v1", category="chair", seeds=(0, 100))
    ```
    * `dataset`: a dataset folder (takes precedence over `category`); `assemblies`: a list of
      `Assembly` objects (takes precedence over both).
    * `category` (`"chair"`, `"table"`, `"storage"` or `"all"`) and `seeds=(first, end)`: the
      procedural furniture to draw from.
    * `max_parts=20`: padding size of the per-part arrays (furniture with more parts is refused).
    * `image_size=64`: side of the diagram images (SB3's CNN extractor needs >= 36).
    * `n_points=128`: points per part in the observation.
    * `reward_mode="dense"` or `"sparse"`.
    * `physics=True`: the physics judge after every placement (off: geometry only).
    * `physics_modes=("jointed", "welded")`: the judge's stability modes (any of `"jointed"`,
      `"welded"`, `"free"`; both defaults are static equilibria, milliseconds a step; `"free"`
      simulates loose parts in PyBullet on CoACD collision hulls, decomposed on a furniture's
      first episode and cached on disk). The env's judge settings are `env.physics_config`
      (`assembly_sim.physics.config.PhysicsConfig`, its thresholds the evaluation's defaults).
    * `settle_seconds=0.25`: simulated time of free settling per step (the `"free"` mode only).
    * `render_mode=None` or `"rgb_array"`; `render_size=256`: the picture is the step diagram
      beside the shaded scene, `(render_size, 2 * render_size, 3)`.
    * `distance_cost_weight=1.0`, `correct_reward_weight=1.0`, `penetration_cost_weight=0.5`,
      `stability_cost_weight=1.0`: the dense reward's weights (finite numbers).

    ## Version History
    * v0: Initial version.
    * v0, revised: the reward is a weighted sum of named terms with the weights as arguments and
      each term in `info` as `reward_<name>`; the default weights give exactly the earlier reward,
      so the id stays v0.
    * v1: physics by the project's judge on the placed parts' surfaces (the evaluation's
      verdict) instead of convex-hull interpenetration and brief welded settling in the env's own
      PyBullet world: new interpenetrations are measured on the surfaces (concave parts and
      joints no longer count as overlaps), the `displacement` term and its weight become
      `stability` / `stability_cost_weight` (static stability against the slots' ground truth),
      `physics_modes` is new and `settle_seconds` serves the free mode only; `info` carries the
      verdict as `physics_<field>` (`displaced_parts`, `new_displaced`, `max_displacement`,
      `exploded`, `settle_steps` are gone) and the episode's `physics` summary is the final
      verdict. Observations and actions are unchanged. v0 is no longer registered.
    """

    def _observation_spaces(self) -> dict[str, spaces.Space]:
        return {"target_part": spaces.Box(0.0, 1.0, (self.max_parts,), np.float32)}

    def _next_part(self) -> int | None:
        k = len(self._sequence)
        order = self.assembly.order
        return order[k] if k < len(order) else None

    def _select_part(self, action: np.ndarray) -> int:
        return int(self._next_part())

    def _extra_obs(self) -> dict[str, Any]:
        onehot = np.zeros(self.max_parts, np.float32)
        nxt = self._next_part()
        if nxt is not None:
            onehot[nxt] = 1.0
        return {"target_part": onehot}


class ManualAssemblyOrderEnv(SequentialAssemblyEnv):
    """Assemble a furniture part by part from its manual, choosing which part each step adds.

    ## Description
    As `assembly_sim/ManualAssembly-v1`, except that the agent is not told which part the
    current diagram adds: it picks one of the parts not yet placed, then places it. This is the
    full Manual-PA problem (order and poses) posed sequentially.

    ## Action Space
    `Box(-1, 1, (6 + max_parts,), float32)`: entries 0..5 are the pose, decoded as in
    `ManualAssembly-v1` (translation `0.5 * a` for x, y and `0.5 * (a + 1)` for z; axis-angle
    rotation `pi * a`); entries `6 + i` are scores, and the part placed is the argmax of the
    scores over the parts not yet placed (padding and placed parts are ignored; ties go to the
    lowest index). Out-of-range entries are clipped; NaN or infinite entries raise `ValueError`.

    ## Observation Space
    As `ManualAssembly-v1` without `target_part`: `diagram`, `diagram_diff`, `part_points`,
    `part_mask`, `placed`, `placed_poses`, `step`.

    ## Rewards
    As `ManualAssembly-v1`. The chosen part is scored against the slots of its own equivalence
    group, so placing a leg where the seat belongs is wrong whatever the diagram shows.

    ## Starting State
    As `ManualAssembly-v1`.

    ## Episode End
    As `ManualAssembly-v1`; the `episode` summary's `kt` is Kendall's tau between the chosen
    order and the manual's.

    ## Arguments
    As `ManualAssembly-v1`.

    ## Version History
    * v0: Initial version.
    * v0, revised: as `ManualAssembly-v0` (named reward terms, their weights as arguments).
    * v1: as `ManualAssembly-v1` (the physics judge on the placed parts).
    """

    chooses_part = True

    def _select_part(self, action: np.ndarray) -> int:
        n = self.assembly.n_parts
        scores = np.asarray(action[A.POSE_DIMS : A.POSE_DIMS + n], dtype=np.float64)
        scores = np.where(self._placed, -np.inf, scores)
        return int(np.argmax(scores))
