#!/bin/sh
# Interleaved A/B on the soft-shadow scene (BENCHMARKS.md, Shadows): no shadows, the
# default shadows with cached maps (a static scene's second and later frames), and the
# same drawn every frame (--no-shadow-cache), 5 rounds of 10 timed frames each.
# Usage: cargo build --release && sh assets/bench/shadows_ab.sh
cd "$(dirname "$0")/../.."
for i in 1 2 3 4 5; do
  for c in none cached drawn; do
    case $c in
      none) args="--shadows 0";;
      cached) args="--shadows 1024";;
      drawn) args="--shadows 1024 --no-shadow-cache";;
    esac
    ${LAMPLIGHT:-target/release/lamplight} render assets/scenes/shadows_spot_area.gltf --out ${TMPDIR:-/tmp}/ab_$c.png --size 640x360 --frames 10 $args --stats ${TMPDIR:-/tmp}/ab_${c}_$i.json > /dev/null
  done
done
python3 - <<'PY'
import json, os, statistics as st
t = os.environ.get("TMPDIR", "/tmp")
for c in ["none","cached","drawn"]:
    runs=[json.load(open(f"{t}/ab_{c}_{i}.json")) for i in range(1,6)]
    fm=[r["frame_ms"] for r in runs]
    def pm(name):
        v=[p["ms"] for r in runs for p in r["passes"] if p["name"]==name and p["ms"]]
        return round(st.median(v),1) if v else None
    print(c, "frame median of medians", round(st.median(fm),1), "runs", [round(x,1) for x in fm],
          "shadows", pm("shadows"), "lighting", pm("clustered_lighting"), "gbuffer", pm("gbuffer"),
          "first", round(st.median([r["first_frame_ms"] for r in runs]),1), "second", round(st.median([r["second_frame_ms"] for r in runs]),1),
          "upload last", runs[-1]["upload_bytes_last_frame"], runs[-1]["shadow_maps_last_frame"][0]["state"] if runs[-1]["shadow_maps_last_frame"] else "-")
PY
