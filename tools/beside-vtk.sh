#!/usr/bin/env bash
# lfsn's ray caster and VTK 9.7's fixed-point CPU ray caster on the same job, run in turn, round
# after round, so that a machine whose speed drifts slows both alike; prints the README's
# Benchmarks table (ranges and medians over the rounds) and each round's times.
#
#   tools/beside-vtk.sh [ROUNDS]        (default 5; a round takes about 1.5 minutes on 2 cores)
#
# A round: the peer script at the bounding-sphere framing, close (DIST_SCALE=0.5) and shaded;
# then benches/raycast.rs at each framing (LFSN_BENCH_RUNS=5, the peer's view direction) and
# `lfsn render` of benches/scenes/anchors-shaded.toml. Needs the peer script
# (LFSN_ANCHORS_DIR, default ../shared/anchors) and a Python with VTK 9.7 (VTK_PYTHON, default
# /tmp/vtkenv/bin/python; the anchors' README says how to make one), and the MNI volume in
# LFSN_DATA_DIR (default ../shared/data). Raw results stay in LFSN_BESIDE_VTK_DIR (default: a
# new temporary directory, named at the end).
set -euo pipefail
cd "$(dirname "$0")/.."

rounds=${1:-5}
anchors=${LFSN_ANCHORS_DIR:-../shared/anchors}
py=${VTK_PYTHON:-/tmp/vtkenv/bin/python}
if ! [[ "$rounds" =~ ^[1-9][0-9]*$ ]]; then
    echo "beside-vtk: ROUNDS must be a whole number of at least 1, not '$rounds'" >&2
    exit 2
fi
if [ ! -f "$anchors/vtk_lightfield.py" ]; then
    echo "beside-vtk: no peer script at $anchors/vtk_lightfield.py (set LFSN_ANCHORS_DIR)" >&2
    exit 2
fi
if ! "$py" -c 'import vtk' 2>/dev/null; then
    echo "beside-vtk: $py cannot import vtk (set VTK_PYTHON; $anchors/README.md says how to install it)" >&2
    exit 2
fi
out=${LFSN_BESIDE_VTK_DIR:-$(mktemp -d)}
mkdir -p "$out/vtk-images"

# step NAME COMMAND...: stdout to $out/NAME.json, stderr to $out/NAME.log; a failure names the log.
step() {
    local name=$1
    shift
    if ! "$@" >"$out/$name.json" 2>"$out/$name.log"; then
        echo "beside-vtk: $name failed; its output: $out/$name.log" >&2
        exit 1
    fi
}

cargo build --profile dev --quiet
cargo bench --profile dev --bench raycast --no-run --quiet

for k in $(seq "$rounds"); do
    echo "round $k of $rounds" >&2
    for job in "1 0 bounding" "0.5 0 close" "1 1 shaded"; do
        read -r dist shade name <<<"$job"
        step "vtk-$k-$name" env VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow LP_NUM_THREADS=2 \
            DIST_SCALE="$dist" "$py" "$anchors/vtk_lightfield.py" --mapper fixed --shade "$shade" \
            --reps 3 --outdir "$out/vtk-images"
    done
    for framing in bounding_sphere close_345; do
        step "lfsn-$k-$framing" env LP_NUM_THREADS=2 LFSN_BENCH_FRAMING="$framing" LFSN_BENCH_RUNS=5 \
            LFSN_BENCH_VIEW=anchors cargo bench --profile dev --bench raycast --quiet
    done
    step "lfsn-$k-shaded" env LP_NUM_THREADS=2 target/debug/lfsn render \
        --scene benches/scenes/anchors-shaded.toml --views all --out "$out/lfsn-images" --json
done

python3 - "$out" "$rounds" <<'EOF'
import json, statistics, sys

out, rounds = sys.argv[1], int(sys.argv[2])

def load(name):
    text = open(f"{out}/{name}.json").read()
    return json.loads(text[text.index("{"):])

rows = []
for k in range(1, rounds + 1):
    r = {}
    for name in ("bounding", "close", "shaded"):
        r["vtk_" + name] = load(f"vtk-{k}-{name}")["median_view_ms"]
    for framing, name in (("bounding_sphere", "bounding"), ("close_345", "close")):
        (res,) = load(f"lfsn-{k}-{framing}")["results"]
        r["skip_" + name] = res["ms_per_view_skip"]
        r["every_" + name] = res["ms_per_view_noskip"]
        r["paired_" + name] = res["skip_speedup_paired"]
    r["skip_shaded"] = load(f"lfsn-{k}-shaded")["timings"]["ms_per_view"]
    for name in ("bounding", "close", "shaded"):
        r["ratio_" + name] = r["skip_" + name] / r["vtk_" + name]
    rows.append(r)

def span(key, fmt="{:.1f}", median=False, unit=""):
    v = [r[key] for r in rows]
    s = f"{fmt.format(min(v))}-{fmt.format(max(v))}{unit}"
    return s + (f", median {fmt.format(statistics.median(v))}{unit}" if median else "")

print("| framing | VTK | lfsn, skipping | lfsn, every sample | lfsn / VTK | skipping's speed-up |")
print("|---|---|---|---|---|---|")
for name, label in (("bounding", "bounding sphere"), ("close", "close, 345 mm")):
    print(f"| {label} | {span('vtk_' + name)} | {span('skip_' + name)} | {span('every_' + name)} "
          f"| {span('ratio_' + name, '{:.2f}', True)} | {span('paired_' + name, '{:.2f}', True, 'x')} |")
print(f"| bounding sphere, shaded | {span('vtk_shaded')} | {span('skip_shaded')} | "
      f"| {span('ratio_shaded', '{:.2f}', True)} | |")
print()
print("| round | VTK bounding / close / shaded | lfsn skipping | lfsn every sample | lfsn / VTK | paired speed-up |")
print("|---|---|---|---|---|---|")
for k, r in enumerate(rows, 1):
    print(f"| {k} | {r['vtk_bounding']:.1f} / {r['vtk_close']:.1f} / {r['vtk_shaded']:.1f} "
          f"| {r['skip_bounding']:.1f} / {r['skip_close']:.1f} / {r['skip_shaded']:.1f} "
          f"| {r['every_bounding']:.1f} / {r['every_close']:.1f} "
          f"| {r['ratio_bounding']:.2f} / {r['ratio_close']:.2f} / {r['ratio_shaded']:.2f} "
          f"| {r['paired_bounding']:.2f} / {r['paired_close']:.2f} |")
EOF
echo "raw results: $out" >&2
