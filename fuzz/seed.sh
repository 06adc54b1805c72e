#!/bin/bash
# Makes the seed corpus in fuzz/corpus/TARGET from what the repository ships:
# every scene (NFF and OBJ cut to 24 KiB at a line end, so that the large SPD
# databases cost what a small one does), step strings, viewer messages, and two
# small checkpoints of a session, one in pixel mode and one in cell mode.
# Needs: python3, cargo. Usage: fuzz/seed.sh
set -eu
root=$(cd "$(dirname "$0")/.." && pwd)
corpus=$root/fuzz/corpus
rm -rf "$corpus"; mkdir -p "$corpus"/{nff,native,obj,steps,checkpoint,viewer,plan}
python3 - "$root" "$corpus" <<'PY'
import gzip, pathlib, sys
root, corpus = map(pathlib.Path, sys.argv[1:])
def read(p):
    data = p.read_bytes()
    return gzip.decompress(data) if p.suffix == ".gz" else data
def window(data, most=24 * 1024):
    if len(data) <= most:
        return data
    cut = data.rfind(b"\n", 0, most)
    return data[: cut + 1 if cut > 0 else most]
for p in sorted((root / "scenes").rglob("*")):
    name = p.name.removesuffix(".gz")
    kind = {".nff": "nff", ".toml": "native", ".obj": "obj"}.get(pathlib.Path(name).suffix)
    if kind:
        (corpus / kind / name).write_bytes(window(read(p)))
steps = ["depth=1; depth=2; depth=5", "reuse=0 depth=3", "cell=16 tolerance=0.05 depth=1; min-cell=1/2 depth=5",
         "auto,budget=50k; auto,budget=200k; auto", "cell=8 inclusion=off region=10,10,100,80; region=all",
         "auto,time=100,budget=none", "reuse=64KiB depth=4; depth=2"]
for k, s in enumerate(steps):
    (corpus / "steps" / f"steps-{k}").write_text(s)
viewer = ['{"type":"set","params":"depth=3 tolerance=0.02"}', '{"type":"auto","on":true}',
          '{"type":"camera","from":[0,0,5],"at":[0,0,0],"up":[0,1,0],"fov":45}',
          '{"type":"overlay","show":"points"}', '{"type":"overlay","show":"cells"}',
          '{"type":"overlay","show":"difference"}', '{"type":"final"}', '{"type":"shown"}']
viewer += ['{"type":"camera","from":[3e38,0,0],"at":[-3e38,0,0],"up":[0,1,0],"fov":40}',
           '{"type":"set","params":"cell=4096 region=0,0,200,200"}']
for k, m in enumerate(viewer):
    (corpus / "viewer" / f"message-{k}").write_text(m)
cam = "v\nfrom 0 0 5\nat 0 0 0\nup 0 1 0\nangle 40\nhither 0\nresolution 64 64\n"
(corpus / "nff" / "far-spheres.nff").write_text(cam + "s -3.4e38 0 0 3.4e38\ns 1e30 1e30 1e30 1e30\n")
(corpus / "nff" / "byte-order-mark.nff").write_text("\ufeff" + cam + "s 0 0 0 1\n")
PY
cd "$root"
cargo build --release -q
for mode in "depth=2; depth=3" "cell=8 depth=1; auto,budget=2k"; do
  n=$(ls "$corpus/checkpoint" | wc -l)
  out=$(mktemp -d)
  target/release/crescendo render scenes/spd/tetra.nff.gz --size 24x16 --steps "$mode" \
    --out-dir "$out" --checkpoint "$corpus/checkpoint/session-$n.ckpt" --keep-checkpoint >/dev/null 2>&1
  rm -rf "$out"
done
# A plain render's journal, kept whole.
n=$(ls "$corpus/checkpoint" | wc -l)
target/release/crescendo render scenes/spd/tetra.nff.gz --size 24x16 -o "$(mktemp -d)/j.png" \
  --checkpoint "$corpus/checkpoint/journal-$n.ckpt" --keep-checkpoint >/dev/null 2>&1
# Plans: one tile, several rectangles, an animation of two frames in rows.
for args in "--tiles 1" "--tiles 5 --rects --align 16" "--tiles 3"; do
  n=$(ls "$corpus/plan" | wc -l)
  # Inside the repository, so that the plan names its scenes by relative paths.
  out=$root/fuzz/plan-seed
  scenes=scenes/spd/tetra.nff.gz; [ "$n" = 2 ] && scenes="scenes/spd/tetra.nff.gz scenes/spd/balls.nff.gz"
  # shellcheck disable=SC2086
  target/release/crescendo plan $scenes --size 96x64 $args --out-dir "$out" >/dev/null 2>&1
  cp "$out/plan.json" "$corpus/plan/plan-$n.json"
  rm -rf "$out"
done
ls "$corpus"/* | wc -l
