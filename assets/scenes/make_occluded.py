#!/usr/bin/env python3
"""The occlusion-culling scene: arena_256 with two long walls in front of its grid and
a camera "occluded" standing behind them, low, looking at the grid through the 5 m gap
between the walls. Most of the 256 instances are hidden behind the walls from there.

Run from this directory: python3 make_occluded.py
"""
import json

from make_shadow_scenes import look_rotation


def main():
    d = json.load(open("arena_256.gltf"))
    box = next(i for i, m in enumerate(d["meshes"]) if m["name"].startswith("box"))
    roots = d["scenes"][0]["nodes"]
    # Walls 29.5 m long, 6 m high, 0.5 m thick at z = 33, leaving x in (-2.5, 2.5) open.
    for name, x in [("wall_left", -17.25), ("wall_right", 17.25)]:
        d["nodes"].append(
            {"name": name, "mesh": box, "translation": [x, 3.0, 33.0], "scale": [29.5, 6.0, 0.5]}
        )
        roots.append(len(d["nodes"]) - 1)
    eye, target = [0.0, 1.7, 40.0], [0.0, 1.2, 0.0]
    d["nodes"].append(
        {"name": "occluded", "camera": 0, "translation": eye, "rotation": look_rotation(eye, target)}
    )
    roots.append(len(d["nodes"]) - 1)
    with open("arena_occluded_256.gltf", "w") as f:
        json.dump(d, f, separators=(",", ":"))


if __name__ == "__main__":
    main()
