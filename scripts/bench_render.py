"""Benchmark: manual step diagrams per second at 224x224 on one core, against PyBullet's TinyRenderer.

The scene is a 20-part shelf-like assembly (boards, round posts and rails, about 200 triangles a
part). It reports the rate of whole manuals (every part rasterised once, then one composite per
step), the rate of single drawings of the full assembly (``render_assembly``), and
``pybullet.getCameraImage`` (DIRECT, ER_TINY_RENDERER) at 224x224 on the same scene and camera.

    python scripts/bench_render.py [--repeat 5] [--size 224]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import trimesh

from assembly_sim import Assembly, build_assembly
from assembly_sim.manual import render_assembly, render_manual


def bench_assembly() -> Assembly:
    """A deterministic 20-part assembly with about 200 triangles per part."""
    meshes, labels, share = [], [], []

    def add(mesh: trimesh.Trimesh, label: str, src: int | None = None) -> None:
        share.append(len(meshes) if src is None else src)
        meshes.append((mesh.vertices, mesh.faces))
        labels.append(label)

    def board(ext, at, subdiv=3):
        m = trimesh.creation.box(ext)
        for _ in range(subdiv):
            m = m.subdivide()
        m.apply_translation(at)
        return m

    # 4 posts (cylinders, 50 sections ~ 196 faces), 5 shelves, 2 sides, back, 8 round rails.
    first = None
    for x in (-0.45, 0.45):
        for y in (-0.2, 0.2):
            post = trimesh.creation.cylinder(0.025, 1.2, sections=50)
            post.apply_translation((x, y, 0.6))
            add(post, "post", first)
            first = 0 if first is None else first
    shelf0 = len(meshes)
    for k in range(5):
        add(board((0.86, 0.36, 0.02), (0, 0, 0.1 + 0.25 * k), subdiv=2), "shelf", None if k == 0 else shelf0)
    side0 = len(meshes)
    for x in (-0.45, 0.45):
        add(board((0.01, 0.36, 1.1), (x, 0, 0.6), subdiv=2), "side", None if x < 0 else side0)
    add(board((0.9, 0.01, 1.1), (0, 0.2, 0.6), subdiv=2), "back")
    rail0 = len(meshes)
    for k in range(8):
        rail = trimesh.creation.cylinder(0.01, 0.86, sections=50)
        rail.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (0, 1, 0)))
        rail.apply_translation((0, -0.2 if k % 2 == 0 else 0.17, 0.2 + 0.125 * k))
        add(rail, "rail", None if k == 0 else rail0)
    return build_assembly("bench20", "storage", meshes, labels, seed=0, share_geometry=share)


def pybullet_rate(asm: Assembly, size: int, repeat: int) -> float:
    """Images per second of pybullet's TinyRenderer on the posed assembly, from manual view 0."""
    import pybullet as pb

    from assembly_sim.manual import frame_camera

    cid = pb.connect(pb.DIRECT)
    try:
        for i, part in enumerate(asm.parts):
            v = asm.world_vertices(i)
            shape = pb.createVisualShape(pb.GEOM_MESH, vertices=v.tolist(),
                                         indices=part.faces.ravel().tolist(), physicsClientId=cid)
            pb.createMultiBody(baseMass=0, baseVisualShapeIndex=shape, physicsClientId=cid)
        cam = frame_camera([asm.world_vertices(i) for i in range(asm.n_parts)], 0, size)
        view = pb.computeViewMatrix(cam.eye.tolist(), cam.target.tolist(), cam.up.tolist())
        proj = pb.computeProjectionMatrixFOV(cam.fov_y_deg, 1.0, 0.01, 10.0)
        pb.getCameraImage(size, size, view, proj, renderer=pb.ER_TINY_RENDERER, physicsClientId=cid)
        t = time.perf_counter()
        for _ in range(repeat):
            pb.getCameraImage(size, size, view, proj, renderer=pb.ER_TINY_RENDERER, physicsClientId=cid)
        return repeat / (time.perf_counter() - t)
    finally:
        pb.disconnect(cid)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="timed repetitions of each measurement")
    parser.add_argument("--size", type=int, default=224)
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    asm = bench_assembly()
    faces = [len(p.faces) for p in asm.parts]
    print(f"scene: {asm.n_parts} parts, {sum(faces)} triangles ({min(faces)}..{max(faces)} per part), "
          f"{args.size}x{args.size}, one core")
    render_manual(asm, size=args.size)  # warm-up
    for label, kw in (("manual, single view", {}), ("manual, multi view", {"views": "multi"})):
        t = time.perf_counter()
        for r in range(args.repeat):
            m = render_manual(asm, size=args.size, seed=r, **kw)
        dt = (time.perf_counter() - t) / args.repeat
        print(f"{label:24s} {m.n_steps / dt:8.1f} diagrams/s  "
              f"({1e3 * dt:.1f} ms per {m.n_steps}-step manual)")
    t = time.perf_counter()
    for _ in range(args.repeat):
        render_assembly(asm, size=args.size)
    single = args.repeat / (time.perf_counter() - t)
    print(f"{'one full drawing':24s} {single:8.1f} images/s")
    tiny = pybullet_rate(asm, args.size, args.repeat)
    print(f"{'pybullet TinyRenderer':24s} {tiny:8.1f} images/s (shaded RGB, no lines)")
    print(f"ratio manual diagrams / TinyRenderer images: {m.n_steps / dt / tiny:.1f}x; "
          f"full drawing / TinyRenderer: {single / tiny:.1f}x")


if __name__ == "__main__":
    main()
