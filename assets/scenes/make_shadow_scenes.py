#!/usr/bin/env python3
"""The shadow bench scenes: arena_0 (no lights) plus one spot light over its middle.

shadows_spot.gltf has a punctual spot light (hard shadows); shadows_spot_area.gltf the
same light with a 0.5 m emitter radius in its extras (soft shadows, PCSS by default).
Run from this directory: python3 make_shadow_scenes.py
"""
import json
import math


def look_rotation(eye, target):
    """Quaternion (x, y, z, w) turning -Z towards target - eye."""
    d = [t - e for t, e in zip(target, eye)]
    n = math.sqrt(sum(c * c for c in d))
    d = [c / n for c in d]
    f = [0.0, 0.0, -1.0]
    axis = [f[1] * d[2] - f[2] * d[1], f[2] * d[0] - f[0] * d[2], f[0] * d[1] - f[1] * d[0]]
    s = math.sqrt(sum(c * c for c in axis))
    angle = math.atan2(s, sum(a * b for a, b in zip(f, d)))
    axis = [c / s for c in axis]
    h = math.sin(angle / 2)
    return [axis[0] * h, axis[1] * h, axis[2] * h, math.cos(angle / 2)]


def main():
    base = json.load(open("arena_0.gltf"))
    eye, target = [12.0, 9.0, 8.0], [0.0, 0.0, 2.0]
    for name, radius in [("shadows_spot", 0.0), ("shadows_spot_area", 0.5)]:
        d = json.loads(json.dumps(base))
        light = {
            "name": "key",
            "type": "spot",
            "color": [1.0, 0.95, 0.9],
            "intensity": 600.0,
            "range": 60.0,
            "spot": {"innerConeAngle": 0.5, "outerConeAngle": 0.75},
        }
        if radius > 0:
            light["extras"] = {"radius": radius}
        d["extensions"]["KHR_lights_punctual"]["lights"] = [light]
        d["nodes"].append({
            "name": "key",
            "translation": eye,
            "rotation": look_rotation(eye, target),
            "extensions": {"KHR_lights_punctual": {"light": 0}},
        })
        d["scenes"][d["scene"]]["nodes"].append(len(d["nodes"]) - 1)
        with open(f"{name}.gltf", "w") as f:
            json.dump(d, f, separators=(",", ":"))


if __name__ == "__main__":
    main()
