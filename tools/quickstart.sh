#!/usr/bin/env bash
# The README's Quick start: `tools/quickstart.sh demo` runs `lfsn demo` (the phantom light field
# synthesised by the shipped model, against ray casting all 36 views), `tools/quickstart.sh test`
# runs the test suite (with the Khronos validation layer). Each first installs the Debian/Ubuntu
# packages that are missing: the Vulkan loader, Mesa's lavapipe CPU driver, the validation layer,
# glslc (shaderc's compiler, which build.rs runs on the kernels), gcc (the linker Rust uses, and
# the compiler of the example C host the tests build), pkg-config (the tests build that host
# against the installed package), and the DejaVu font the plots' text uses.
set -euo pipefail
cd "$(dirname "$0")/.."

packages=(mesa-vulkan-drivers libvulkan1 libvulkan-dev vulkan-validationlayers glslc gcc pkg-config fonts-dejavu-core)
missing=()
for p in "${packages[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
    sudo=""
    [ "$(id -u)" -eq 0 ] || sudo="sudo"
    echo "quickstart: installing ${missing[*]}" >&2
    $sudo apt-get update
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y --no-install-recommends "${missing[@]}"
fi

case "${1:-}" in
    demo)
        cargo run --release -- demo --out demo-out
        ;;
    test)
        log=$(mktemp)
        status=0
        LFSN_VALIDATION=1 cargo test --no-fail-fast 2>&1 | tee "$log" || status=$?
        # One closing line for the whole suite (cargo prints one per test binary).
        awk '/^test result:/ { p += $4; f += $6 } END { printf "tests: %d passed, %d failed\n", p, f }' "$log"
        rm -f "$log"
        exit "$status"
        ;;
    *)
        echo "usage: tools/quickstart.sh demo|test" >&2
        exit 2
        ;;
esac
