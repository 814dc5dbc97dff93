#!/usr/bin/env bash
# Regenerates the committed test bags with the project's own generator, then their
# golden answers (the shipped models replaying them). Both are deterministic: the same
# code gives byte-identical bags (tests/node/bags.rs checks it) and equal answers.
# Run from the repository root: bash tests/bags/make.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo build --release --quiet
rm -rf tests/bags/tour tests/bags/faults
# Arguments also in tests/node/bags.rs (SYNTH_ARGS): keep them equal.
target/release/mmcgan bag synth --out tests/bags/tour --seed 11 --scenario tour \
  --areas 3 --instructions 3 --depth-hz 15 --dwell 1.0
target/release/mmcgan bag synth --out tests/bags/faults --seed 12 --scenario faults \
  --areas 3 --instructions 4 --depth-hz 15 --dwell 1.0
MMCGAN_UPDATE_GOLDEN=1 cargo test --release --test node committed_bags_replay_to_their_golden_answers
