#!/bin/bash
# Width refinement's figures, in four parts:
#   curves      image quality against rays traced for the automatic mode (`auto`,
#               budgets growing geometrically) and for a fixed step sequence, each
#               under every reconstruction of RULES, FLIP and PSNR against the
#               conventional final image at every step. Rays are of every kind, the
#               edge rule's probes counted as eye rays. Writes, per scene,
#               OUT/auto-vs-fixed-NAME.svg (FLIP against rays, every curve), and
#               prints the curves' points and, for each curve, the first step that
#               reaches mean FLIP <= 0.05 (points fraction, time so far, FLIP, PSNR).
#   first       the time of the first image (the root cells' corners: cell=16
#               min-cell=16 depth=1), median of REPS runs.
#   candidates  the step `cell=16` with the eye rays of inclusion-split cells traced
#               among the cell's candidates against the whole BVH (--eye-rays),
#               median of REPS alternating runs of each, the step alone.
#   oracle      each reconstruction of RULES with the cells split in the order of their
#               true error, known from the final image (bench/oracle-split.py; for
#               edges, with `crescendo surfaces`' image): the points fraction at which
#               mean FLIP <= 0.05 and FLIP at 20% of the points, beside auto's when the
#               curves part ran too. Needs numpy and Pillow.
#
# Usage: bench/width-refinement.sh [SCENEDIR]
#   SCENEDIR  holds the scenes as NAME.nff, NAME.nff.gz or NAME.toml (default: scenes/spd)
# Env:
#   PARTS      any of "curves first candidates oracle" (default: "curves first candidates")
#   SCENES     scene names (default "balls mount teapot-s12")
#   FIXED      the fixed sequence (default below: depth first, then tolerance)
#   WIDTH      width parameters added to the first step of every curve, e.g.
#              "inclusion=eye" (default none)
#   RULES      reconstructions, any of "edges bilinear" (default: both)
#   FIRST      the first auto budget in rays (default 10000)
#   GROWTH     each auto step's total over the last's, in percent (default 150)
#   STEPS      auto steps before the last, which runs to the end (default 13)
#   THREADS    threads (default 2)
#   REPS       runs of the timed parts (default 5)
#   OUT        where the plots go (default docs/images)
#   CRESCENDO  the binary (default target/release/crescendo, built when missing)
#   WORK       scratch folder (default /tmp/width-refinement)
# Needs: python3 (to read stats.json and write the SVG); the oracle part also numpy and Pillow.
set -eu
case "${1:-}" in -h|--help) sed -n '2,/^set -eu/p' "$0" | sed '$d; s/^# \{0,1\}//' >&2; exit 2 ;; esac
root=$(cd "$(dirname "$0")/.." && pwd)
. "$root/bench/lib.sh"
SCENEDIR=$(cd "${1:-$root/scenes/spd}" && pwd)
cd "$root"
SCENES=${SCENES:-balls mount teapot-s12}
FIXED=${FIXED:-cell=16 depth=1 tolerance=0.3; depth=2; depth=3; depth=5; tolerance=0.1; tolerance=0.03; tolerance=0.01; tolerance=0.003}
FIRST=${FIRST:-10000}; GROWTH=${GROWTH:-150}; STEPS=${STEPS:-13}; THREADS=${THREADS:-2}; REPS=${REPS:-5}
OUT=${OUT:-docs/images}; WORK=${WORK:-/tmp/width-refinement}
PARTS=${PARTS:-curves first candidates}
has() { [[ " $PARTS " == *" $1 "* ]]; }
CRESCENDO=${CRESCENDO:-target/release/crescendo}
[ -x "$CRESCENDO" ] || cargo build --release -q
mkdir -p "$WORK" "$OUT"


# Budgets per step so that the totals grow by GROWTH percent a step from FIRST.
RULES=${RULES:-edges bilinear}
AUTO="auto,budget=$FIRST${WIDTH:+ $WIDTH}"; total=$FIRST
[ -n "${WIDTH:-}" ] && FIXED="${FIXED%%;*} $WIDTH;${FIXED#*;}"
for _ in $(seq 2 "$STEPS"); do
  next=$((total * GROWTH / 100)); AUTO="$AUTO; auto,budget=$((next - total))"; total=$next
done
AUTO="$AUTO; auto,budget=none"

echo "$THREADS threads; $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //')"
has curves && { echo "auto:  $AUTO"; echo "fixed: $FIXED"; echo "each with reconstruct= $RULES"; }
for name in $SCENES; do
  f=$(scene_file "$name")
  for rule in $RULES; do
    for mode in auto fixed; do
      has curves || continue
      steps=$AUTO; [ $mode = fixed ] && steps=$FIXED
      # The rule joins the first step's parameters; the others keep it.
      case $steps in
        *";"*) steps="${steps%%;*} reconstruct=$rule;${steps#*;}" ;;
        *) steps="$steps reconstruct=$rule" ;;
      esac
      rm -rf "$WORK/$name-$mode-$rule"
      "$CRESCENDO" render "$f" --threads "$THREADS" --steps "$steps" --reference full --out-dir "$WORK/$name-$mode-$rule" >/dev/null 2>&1
    done
  done
  if has oracle; then
    first_rule=${RULES%% *}
    reference=$WORK/$name-auto-$first_rule/reference.png
    if ! has curves; then
      reference=$WORK/$name-reference.png
      "$CRESCENDO" render "$f" --threads "$THREADS" -o "$reference" >/dev/null 2>&1
    fi
    for rule in $RULES; do
      surfaces=()
      if [ "$rule" = edges ]; then
        "$CRESCENDO" surfaces "$f" --threads "$THREADS" -o "$WORK/$name-surfaces.png" 2>/dev/null
        surfaces=(--surfaces "$WORK/$name-surfaces.png")
      fi
      "$root/bench/oracle-split.py" "$reference" "${surfaces[@]}" --crescendo "$CRESCENDO" \
        --work "$WORK/$name-oracle-$rule" --json >"$WORK/$name-oracle-$rule.json"
    done
  fi
  for k in $(seq "$REPS"); do
    if has first; then
      rm -rf "$WORK/$name-first-$k"
      "$CRESCENDO" render "$f" --threads "$THREADS" --steps "cell=16 min-cell=16 depth=1" --out-dir "$WORK/$name-first-$k" >/dev/null 2>&1
    fi
    if has candidates; then
      for eye in candidates bvh; do
        rm -rf "$WORK/$name-$eye-$k"
        "$CRESCENDO" render "$f" --threads "$THREADS" --steps "cell=16" --eye-rays $eye --out-dir "$WORK/$name-$eye-$k" >/dev/null 2>&1
      done
    fi
  done
done

python3 - "$WORK" "$OUT" "$REPS" "$PARTS" "$RULES" $SCENES <<'PY'
import json, statistics, sys
work, out, reps, parts, rules, names = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4].split(), sys.argv[5].split(), sys.argv[6:]
KINDS = ("eye", "reflected", "transmitted", "shadow", "retraced")

def curve(path):
    steps = json.load(open(path))["steps"]
    rays = ms = 0
    points = []
    for s in steps:
        # Probes are among the eye rays where stats.json counts them (`rays.probes`).
        rays += sum(s["rays"][k] for k in KINDS) + (0 if "probes" in s["rays"] else s.get("edge_probes", 0))
        ms += s["elapsed_ms"]
        psnr = s["psnr"] if s["psnr"] != "inf" else 99.0
        points.append(dict(rays=rays, ms=ms, flip=s["flip"], psnr=psnr, fraction=s["points_fraction"]))
    return points

def svg(name, curves):
    W, H, L, R, T, B = 560, 376, 70, 20, 46, 50
    import math
    xs = [p["rays"] for c in curves.values() for p in c]
    ys = [p["flip"] for c in curves.values() for p in c]
    x0, x1 = math.log10(min(xs)), math.log10(max(xs))
    y1 = max(ys) * 1.05
    px = lambda r: L + (math.log10(r) - x0) / max(x1 - x0, 1e-9) * (W - L - R)
    py = lambda f: T + (1 - f / y1) * (H - T - B)
    o = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="12">',
         f'<rect width="{W}" height="{H}" fill="white"/>',
         f'<text x="{W/2}" y="18" text-anchor="middle" font-size="14">{name}: mean FLIP against rays traced</text>',
         f'<line x1="{L}" y1="{H-B}" x2="{W-R}" y2="{H-B}" stroke="black"/><line x1="{L}" y1="{T}" x2="{L}" y2="{H-B}" stroke="black"/>']
    for e in range(math.floor(x0), math.ceil(x1) + 1):
        for m in (1, 2, 5):
            r = m * 10 ** e
            if min(xs) <= r <= max(xs):
                x = px(r)
                o.append(f'<line x1="{x:.1f}" y1="{H-B}" x2="{x:.1f}" y2="{H-B+4}" stroke="black"/>')
                o.append(f'<text x="{x:.1f}" y="{H-B+17}" text-anchor="middle">{r:.0e}</text>'.replace("e+0", "e"))
    tick = next(t for t in (0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0) if y1 / t <= 6)
    for k in range(int(y1 / tick) + 1):
        f = k * tick
        o.append(f'<line x1="{L-4}" y1="{py(f):.1f}" x2="{L}" y2="{py(f):.1f}" stroke="black"/>')
        o.append(f'<text x="{L-7}" y="{py(f)+4:.1f}" text-anchor="end">{f:.2f}</text>')
    if y1 > 0.05:
        o.append(f'<line x1="{L}" y1="{py(0.05):.1f}" x2="{W-R}" y2="{py(0.05):.1f}" stroke="#999" stroke-dasharray="4 3"/>')
        o.append(f'<text x="{W-R-4}" y="{py(0.05)-4:.1f}" text-anchor="end" fill="#666">FLIP 0.05</text>')
    o.append(f'<text x="{(L+W-R)/2}" y="{H-12}" text-anchor="middle">rays traced (all kinds and probes, log scale)</text>')
    colours = {"auto": "#d62728", "fixed": "#1f77b4"}
    for k, ((mode, rule), c) in enumerate(curves.items()):
        # The first rule is drawn solid, the others dashed.
        dash = "" if rule == rules[0] else ' stroke-dasharray="6 4"'
        pts = " ".join(f"{px(p['rays']):.1f},{py(p['flip']):.1f}" for p in c)
        o.append(f'<polyline points="{pts}" fill="none" stroke="{colours[mode]}" stroke-width="2"{dash}/>')
        o += [f'<circle cx="{px(p["rays"]):.1f}" cy="{py(p["flip"]):.1f}" r="3" fill="{colours[mode]}"/>' for p in c]
        # The legend in a row above the plot, clear of every curve.
        x = L + 10 + 120 * k
        o.append(f'<line x1="{x}" y1="{T-14}" x2="{x+18}" y2="{T-14}" stroke="{colours[mode]}" stroke-width="2"{dash}/>')
        o.append(f'<text x="{x+22}" y="{T-10}" fill="{colours[mode]}">{mode}, {rule}</text>')
    o.append("</svg>")
    path = f"{out}/auto-vs-fixed-{name}.svg"
    open(path, "w").write("\n".join(o) + "\n")
    return path

if "curves" in parts:
    firsts = []
    print("\n| scene | mode | reconstruct | step | rays so far | points | ms so far | FLIP | PSNR |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in names:
        curves = {(m, r): curve(f"{work}/{name}-{m}-{r}/stats.json") for r in rules for m in ("auto", "fixed")}
        for (mode, rule), c in curves.items():
            for k, p in enumerate(c):
                print(f"| {name} | {mode} | {rule} | {k+1} | {p['rays']} | {100*p['fraction']:.1f}% | {p['ms']:.0f} | {p['flip']:.4f} | {p['psnr']:.2f} |")
            hit = next((p for p in c if p["flip"] <= 0.05), None)
            firsts.append((name, mode, rule, hit))
        print(f"plot: {svg(name, curves)}", file=sys.stderr)

    print("\nFirst step at mean FLIP <= 0.05 (rays: of every kind, probes counted):\n")
    print("| scene | mode | reconstruct | points fraction | rays so far | ms so far | FLIP | PSNR |")
    print("|---|---|---|---|---|---|---|---|")
    for name, mode, rule, p in firsts:
        if p is None:
            print(f"| {name} | {mode} | {rule} | not reached | | | | |")
        else:
            print(f"| {name} | {mode} | {rule} | {100*p['fraction']:.1f}% | {p['rays']} | {p['ms']:.0f} | {p['flip']:.4f} | {p['psnr']:.2f} |")

if "oracle" in parts:
    print("\nThe oracle's split order (true error, known from the final image) against auto's, same cells and reconstruction:\n")
    print("| scene | reconstruct | points at mean FLIP <= 0.05: oracle | auto | mean FLIP at 20% of the points: oracle | auto |")
    print("|---|---|---|---|---|---|")
    for name in names:
        for rule in rules:
            o = json.load(open(f"{work}/{name}-oracle-{rule}.json"))
            cell = lambda f: f"{100 * f:.1f}%" if f is not None else "not reached"
            auto_first = auto_flip = "-"
            if "curves" in parts:
                c = curve(f"{work}/{name}-auto-{rule}/stats.json")
                auto_first = cell(next((p["fraction"] for p in c if p["flip"] <= 0.05), None))
                below = [p["flip"] for p in c if p["fraction"] <= 0.20]
                auto_flip = f"{below[-1]:.4f}" if below else "-"
            flip20 = o["flip_at"]["0.20"]
            print(f"| {name} | {rule} | {cell(o['first_at_flip'])} | {auto_first} | {flip20 if flip20 is None else f'{flip20:.4f}'} | {auto_flip} |")

if "first" in parts:
    print("\nFirst image (cell=16 min-cell=16 depth=1: the root corners), the step alone, median of", reps, "runs:\n")
    print("| scene | size | ms | points fraction |")
    print("|---|---|---|---|")
    for name in names:
        runs = [json.load(open(f"{work}/{name}-first-{k}/stats.json")) for k in range(1, reps + 1)]
        ms = statistics.median(r["steps"][0]["elapsed_ms"] for r in runs)
        print(f"| {name} | {runs[0]['width']}x{runs[0]['height']} | {ms:.2f} | {100*runs[0]['steps'][0]['points_fraction']:.2f}% |")

if "candidates" in parts:
    print("\nThe step cell=16, eye rays of inclusion-split cells among their candidates or in the BVH, median of", reps, "alternating runs:\n")
    print("| scene | eye rays | of them among candidates | BVH (ms) | candidates (ms) | speed-up |")
    print("|---|---|---|---|---|---|")
    for name in names:
        step = lambda eye, k: json.load(open(f"{work}/{name}-{eye}-{k}/stats.json"))["steps"][0]
        ms = {eye: statistics.median(step(eye, k)["elapsed_ms"] for k in range(1, reps + 1)) for eye in ("bvh", "candidates")}
        s = step("candidates", 1)
        print(f"| {name} | {s['rays']['eye']} | {s['candidate_eye_rays']} | {ms['bvh']:.1f} | {ms['candidates']:.1f} | {ms['bvh'] / ms['candidates']:.3f}x |")
PY
