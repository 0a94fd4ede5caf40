#!/usr/bin/env bash
# Provision the CPU half of libtorch 2.11 that `tch = "=0.24.0"` (crates/learn)
# builds and runs against, into an ignored project-local folder.
#
# The only reachable source of libtorch is PyPI's `torch==2.11.0` wheel (a CUDA
# build, ~530 MB). We keep just what CPU training needs: the headers,
# libtorch_cpu, libc10 and the OpenMP runtime, plus the two small CUDA
# libraries libtorch_cpu is linked against (libcudart, libcupti; never called
# on a CPU-only run). libtorch.so itself would pull in the whole CUDA stack,
# so it is replaced by an empty shared library: tch only needs the name to link.
#
# Usage:  scripts/provision-libtorch.sh [DEST]      (DEST default: .libtorch)
# Env:    TORCH_WHEEL=/path/to/torch-2.11.0-...whl  use this wheel, no download
#         ELAST_LIBTORCH_FORCE=1                    rebuild DEST even if present
# Then:   LIBTORCH=$DEST LIBTORCH_CXX11_ABI=1 (set by .cargo/config.toml for
#         the default DEST), and $DEST/lib on the run-time library path (the
#         crates that link torch embed it as an rpath).
# Idempotent: a complete DEST is a fast no-op.
set -euo pipefail

TORCH_VERSION=2.11.0
CUDART_VERSION=13.0.96
CUPTI_VERSION=13.0.85

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
dest="${1:-$root/.libtorch}"
case "$dest" in /*) ;; *) dest="$PWD/$dest" ;; esac

complete() {
    [[ -f "$dest/build-version" ]] &&
        [[ "$(cat "$dest/build-version")" == "$TORCH_VERSION" ]] &&
        [[ -f "$dest/.complete" ]] &&
        for f in libtorch_cpu.so libc10.so libtorch.so libgomp.so.1 libcudart.so.13 libcupti.so.13; do
            [[ -e "$dest/lib/$f" ]] || return 1
        done &&
        [[ -f "$dest/include/torch/csrc/api/include/torch/torch.h" ]]
}

if [[ -z "${ELAST_LIBTORCH_FORCE:-}" ]] && complete; then
    exit 0
fi

for tool in python3 cc readelf; do
    command -v "$tool" >/dev/null || { echo "provision-libtorch: needs $tool" >&2; exit 1; }
done

work="$(mktemp -d "${TMPDIR:-/tmp}/elast-libtorch.XXXXXX")"
trap 'rm -rf "$work"' EXIT
echo "provision-libtorch: building $dest (libtorch $TORCH_VERSION, CPU parts)" >&2

wheel="${TORCH_WHEEL:-}"
if [[ -z "$wheel" ]]; then
    # The wheel's Python tag only names the interpreter it was built for; we
    # use no Python, so ask for the cp311 build whatever python3 is here.
    python3 -m pip download --no-deps --only-binary=:all: \
        --platform manylinux_2_28_x86_64 --python-version 3.11 \
        -d "$work/wheels" "torch==$TORCH_VERSION" >&2
    wheel="$(ls "$work"/wheels/torch-"$TORCH_VERSION"-*.whl)"
fi
python3 -m pip download --no-deps --only-binary=:all: \
    --platform manylinux_2_28_x86_64 --platform manylinux_2_25_x86_64 \
    --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 \
    --python-version 3.11 -d "$work/wheels" "nvidia-cuda-runtime==$CUDART_VERSION" \
    "nvidia-cuda-cupti==$CUPTI_VERSION" >&2

stage="$work/libtorch"
mkdir -p "$stage/lib"
python3 - "$wheel" "$stage" "$work"/wheels/nvidia_cuda_runtime-*.whl "$work"/wheels/nvidia_cuda_cupti-*.whl <<'PY'
import os, shutil, sys, zipfile

torch_wheel, stage, *nvidia = sys.argv[1:]
lib = os.path.join(stage, "lib")

def copy(z, name, target):
    with z.open(name) as src, open(target, "wb") as dst:
        shutil.copyfileobj(src, dst, 1 << 20)

with zipfile.ZipFile(torch_wheel) as z:
    names = z.namelist()
    for n in names:
        if n.startswith("torch/include/") and not n.endswith("/"):
            target = os.path.join(stage, n[len("torch/"):])
            os.makedirs(os.path.dirname(target), exist_ok=True)
            copy(z, n, target)
    # The OpenMP runtime may carry a hashed name (libgomp-<hash>.so.1);
    # keep whatever name the wheel has, since NEEDED entries reference it.
    wanted = [n for n in names if n.startswith("torch/lib/") and (
        n.endswith("/libtorch_cpu.so") or n.endswith("/libc10.so")
        or os.path.basename(n).startswith("libgomp"))]
    for n in wanted:
        copy(z, n, os.path.join(lib, os.path.basename(n)))
for w in nvidia:
    with zipfile.ZipFile(w) as z:
        for n in z.namelist():
            b = os.path.basename(n)
            if b in ("libcudart.so.13", "libcupti.so.13"):
                copy(z, n, os.path.join(lib, b))
PY

# Every NEEDED entry of the kept libraries must be in lib/ or be a system one.
for so in "$stage"/lib/*.so*; do
    while read -r needed; do
        case "$needed" in
            libc.so.*|libm.so.*|libdl.so.*|libpthread.so.*|librt.so.*|libutil.so.*|libgcc_s.so.*|libstdc++.so.*|ld-linux*) ;;
            *) [[ -e "$stage/lib/$needed" ]] || { echo "provision-libtorch: $(basename "$so") needs $needed, not in the kept set" >&2; exit 1; } ;;
        esac
    done < <(readelf -d "$so" | sed -n 's/.*(NEEDED).*\[\(.*\)\]/\1/p')
done

# tch links -ltorch_cpu -ltorch -lc10 -lgomp: an empty libtorch.so satisfies
# -ltorch without the CUDA stack, and libgomp.so lets -lgomp find the
# wheel's runtime rather than the compiler's.
cc -shared -o "$stage/lib/libtorch.so" -x c /dev/null
gomp="$(cd "$stage/lib" && ls libgomp*.so.1 | head -n1)"
ln -sf "$gomp" "$stage/lib/libgomp.so"
echo "$TORCH_VERSION" > "$stage/build-version"
touch "$stage/.complete"

# Replace DEST in one rename so that a concurrent or interrupted run never
# leaves a half-filled folder behind.
mkdir -p "$(dirname "$dest")"
rm -rf "$dest.old"
[[ -e "$dest" ]] && mv "$dest" "$dest.old"
mv "$stage" "$dest" 2>/dev/null || { cp -a "$stage" "$dest.new" && mv "$dest.new" "$dest"; }
rm -rf "$dest.old"
echo "provision-libtorch: ready: $dest ($(du -sh "$dest" | cut -f1))" >&2
