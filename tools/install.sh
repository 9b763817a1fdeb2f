#!/usr/bin/env bash
# Installs lfsn for C hosts: PREFIX/lib/liblfsn.a and liblfsn.so, PREFIX/include/lfsn.h and
# PREFIX/lib/pkgconfig/lfsn.pc, after building the library (release profile; --dev for the dev
# profile the tests use). A host then builds with
#   cc host.c $(pkg-config --cflags --libs lfsn)            (shared)
#   cc host.c $(pkg-config --cflags --libs --static lfsn)   (with -static or only the .a present)
# usage: tools/install.sh [--prefix DIR] [--dev]   (default prefix /usr/local)
set -euo pipefail
cd "$(dirname "$0")/.."

prefix=/usr/local
profile=release
while [ $# -gt 0 ]; do
    case "$1" in
        --prefix) prefix="${2:?--prefix needs a directory}"; shift 2 ;;
        --dev) profile=dev; shift ;;
        *) echo "usage: tools/install.sh [--prefix DIR] [--dev]" >&2; exit 2 ;;
    esac
done

target="${CARGO_TARGET_DIR:-target}"
if [ "$profile" = release ]; then
    cargo build --lib --release
    built="$target/release"
else
    cargo build --lib
    built="$target/debug"
fi
version=$(sed -n 's/^version = "\(.*\)"$/\1/p' Cargo.toml | head -n 1)

install -d "$prefix/lib/pkgconfig" "$prefix/include"
install -m 644 "$built/liblfsn.a" "$prefix/lib/liblfsn.a"
install -m 755 "$built/liblfsn.so" "$prefix/lib/liblfsn.so"
install -m 644 include/lfsn.h "$prefix/include/lfsn.h"
# Written to a temporary name and renamed, as every output of lfsn is.
cat > "$prefix/lib/pkgconfig/lfsn.pc.tmp" <<PC
prefix=$prefix
libdir=\${prefix}/lib
includedir=\${prefix}/include

Name: lfsn
Description: Light-field synthesis of volume visualizations on Vulkan compute
Version: $version
Cflags: -I\${includedir}
Libs: -L\${libdir} -llfsn
Libs.private: -lm -ldl -lpthread
PC
mv "$prefix/lib/pkgconfig/lfsn.pc.tmp" "$prefix/lib/pkgconfig/lfsn.pc"
echo "install: lfsn $version into $prefix" >&2
