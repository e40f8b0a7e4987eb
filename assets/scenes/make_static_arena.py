#!/usr/bin/env python3
"""The static/dynamic shadow-caster scenes: arena_N with its floor, every box and all
but every eighth sphere marked static casters (node extras {"lamplight_static": true}),
so `render --animate-dynamic` moves only the 16 unmarked spheres, each on its own 0.75 m
circle inside the shadowed lights' volumes (issue 24: static and dynamic casters cached
apart). Geometry, lights and camera are arena_N's.

Run from this directory: python3 make_static_arena.py  (writes arena_static_64.gltf and
arena_static_256.gltf)
"""
import json


def main():
    for n in (64, 256):
        d = json.load(open(f"arena_{n}.gltf"))
        spheres = 0
        for node in d["nodes"]:
            if "mesh" not in node:
                continue
            name = node.get("name", "")
            if name.startswith("sphere"):
                spheres += 1
                if spheres % 8 == 0:
                    continue
            node.setdefault("extras", {})["lamplight_static"] = True
        with open(f"arena_static_{n}.gltf", "w") as f:
            json.dump(d, f, separators=(",", ":"))
            f.write("\n")


if __name__ == "__main__":
    main()
