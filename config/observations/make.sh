#!/usr/bin/env bash
# Regenerates the pre-collected observations of config/areas.toml from the project's
# own generator (seed 4242, 60 samples; the generator is deterministic, so the PNGs
# come out byte-identical). Run from the repository root: bash config/observations/make.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cargo run --release --quiet -- dataset synth --out "$tmp/set" --seed 4242 --samples 60 --pairing quota --quiet
# sample id -> file name (area ids and camera poses are in config/areas.toml)
for pair in s000040:table-1-near-left s000037:desk-3-left s000008:shelf-1-level-2 \
            s000015:shelf-2-level-2 s000002:drawer-2-drawer-1 s000021:table-4-near-right \
            s000023:shelf-2-level-1; do
  cp "$tmp/set/depth/${pair%%:*}.png" "config/observations/${pair#*:}.png"
done
grep -E '"id":"(s000040|s000037|s000008|s000015|s000002|s000021|s000023)"' "$tmp/set/samples.jsonl" \
  | python3 -c 'import json,sys
# The map entry (size, clearance, reach) comes from the manifest and the sample facts;
# side_edges in config/areas.toml from the catalogue (src/dataset/catalog.rs).
areas = {a["id"]: a for a in json.load(open(sys.argv[1]))["areas"]}
for l in sys.stdin:
    d = json.loads(l)
    a = areas[d["area_id"]]
    print(d["id"], d["area_id"], d["furniture"], d["target_height_m"], d["camera_height_m"], d["camera_tilt_rad"],
          "size", a["size_m"], "clearance", a["clearance_m"], "reach", d["facts"]["reach_depth_m"])' "$tmp/set/manifest.json"
