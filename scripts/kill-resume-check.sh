#!/usr/bin/env bash
# Crash safety of `elast reproduce`: a run killed with SIGKILL at random
# points and resumed must end with the same records as one that was never
# interrupted (every field but the timings).
#
#   scripts/kill-resume-check.sh [KILLS] [WORK_DIR]
#
# KILLS (default 10) kills, each at a random moment of a resumed run (half
# of them in its first 15 s, where collection and training run); a small
# quick grid (block-s, ELAST and Random, 2 cases) keeps it short.
set -euo pipefail
kills="${1:-10}"
work="${2:-$(mktemp -d)}"
mkdir -p "$work"
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
elast="$root/target/release/elast"
[ -x "$elast" ] || (cd "$root" && cargo build --release -p elast-cli)
args=(reproduce --quick --env block-s --seeds 0 --methods elast,random --cases 2 --episodes 40)

echo "uninterrupted run into $work/whole"
began=$(date +%s)
"$elast" "${args[@]}" --out "$work/whole" > "$work/whole.log" 2>&1
took=$(( $(date +%s) - began ))
echo "took ${took} s"

rm -rf "$work/killed"
# The first half of the kills fall in the first 15 s of a run (collection
# and training, which a resumed run redoes or skips first); the rest anywhere.
early=$(( took < 15 ? (took > 1 ? took : 2) : 15 ))
for i in $(seq 1 "$kills"); do
  if [ "$i" -le $(( (kills + 1) / 2 )) ]; then
    delay=$(( RANDOM % early ))
  else
    delay=$(( RANDOM % (took > 1 ? took : 2) ))
  fi
  "$elast" "${args[@]}" --out "$work/killed" >> "$work/killed.log" 2>&1 &
  pid=$!
  sleep "$delay"
  if kill -9 "$pid" 2>/dev/null; then
    echo "kill $i: SIGKILL after ${delay} s"
  else
    echo "kill $i: the run had finished before ${delay} s"
  fi
  wait "$pid" 2>/dev/null || true
done
echo "resuming to the end"
"$elast" "${args[@]}" --out "$work/killed" >> "$work/killed.log" 2>&1

python3 - "$work/whole" "$work/killed" <<'EOF'
import json, pathlib, sys
a, b = (pathlib.Path(p) for p in sys.argv[1:3])
def cells(root):
    out = {}
    for p in sorted((root / "runs").glob("*/seed*/eval/*/*.json")):
        if p.name.endswith(".record.json"):
            continue
        c = json.loads(p.read_text())
        c.pop("train_seconds", None)
        for e in c["episodes"]:
            e.pop("planning_seconds", None)
        out[str(p.relative_to(root))] = c
    return out
ca, cb = cells(a), cells(b)
assert ca, "no cells in the uninterrupted run"
assert ca.keys() == cb.keys(), f"cells differ: {sorted(ca.keys() ^ cb.keys())}"
bad = [k for k in ca if ca[k] != cb[k]]
assert not bad, f"records differ: {bad}"
tmp = [str(p) for p in b.rglob("*.tmp")]
assert not tmp, f"temporary files left: {tmp}"
print(f"same {len(ca)} cells after the kills; no temporary files left")
EOF
