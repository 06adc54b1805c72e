#!/bin/bash
# Makes the seed corpus in fuzz/corpus/TARGET from what the repository ships:
# every scene (NFF and OBJ cut to 24 KiB at a line end, so that the large SPD
# databases cost what a small one does), step strings, viewer messages, and two
# small checkpoints of a session, one in pixel mode and one in cell mode.
# Needs: python3, cargo. Usage: fuzz/seed.sh
set -eu
root=$(cd "$(dirname "$0")/.." && pwd)
corpus=$root/fuzz/corpus
rm -rf "$corpus"; mkdir -p "$corpus"/{nff,native,obj,steps,checkpoint,viewer}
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
for k, m in enumerate(viewer):
    (corpus / "viewer" / f"message-{k}").write_text(m)
PY
cd "$root"
cargo build --release -q
for mode in "depth=2; depth=3" "cell=8 depth=1; auto,budget=2k"; do
  n=$(ls "$corpus/checkpoint" | wc -l)
  out=$(mktemp -d)
  target/release/crescendo render scenes/spd/tetra.nff.gz --size 24x16 --steps "$mode" \
    --out-dir "$out" --checkpoint "$corpus/checkpoint/session-$n.ckpt" >/dev/null 2>&1
  rm -rf "$out"
done
ls "$corpus"/* | wc -l
