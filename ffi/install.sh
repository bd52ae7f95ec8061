#!/usr/bin/env bash
# Builds liblanecast (the C ABI of lanecast-client) and installs it for C and C++ users:
#
#   PREFIX/include/lanecast.h, lanecast.hpp
#   PREFIX/lib/liblanecast.so.X.Y.Z, liblanecast.so.X.Y (the SONAME), liblanecast.so
#   PREFIX/lib/liblanecast.a
#   PREFIX/lib/pkgconfig/lanecast.pc, lanecast-static.pc
#   PREFIX/lib/cmake/lanecast/lanecastConfig.cmake, lanecastConfigVersion.cmake
#
# Usage: ffi/install.sh [PREFIX]          (default /usr/local; run ldconfig after a system prefix)
#   LANECAST_PROFILE=release              cargo profile to build with (CI uses `test`, whose
#                                         dependencies `cargo test` has already built)
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
prefix="${1:-/usr/local}"
profile="${LANECAST_PROFILE:-release}"

version="$(sed -n '/^\[workspace.package\]/,/^\[/s/^version = "\(.*\)"/\1/p' "$root/Cargo.toml")"
major="${version%%.*}"
minor="${version#*.}"
minor="${minor%%.*}"
if [ "$major" = 0 ]; then soversion="0.$minor"; else soversion="$major"; fi

cargo build --manifest-path "$root/Cargo.toml" --locked --profile "$profile" -p lanecast-ffi
target="${CARGO_TARGET_DIR:-$root/target}"
case "$profile" in
  dev | test) out="$target/debug" ;;
  bench) out="$target/release" ;;
  *) out="$target/$profile" ;;
esac

mkdir -p "$prefix/include" "$prefix/lib/pkgconfig" "$prefix/lib/cmake/lanecast"
prefix="$(cd "$prefix" && pwd)"
install -m 644 "$root/ffi/include/lanecast.h" "$root/ffi/include/lanecast.hpp" "$prefix/include/"
install -m 755 "$out/liblanecast.so" "$prefix/lib/liblanecast.so.$version"
install -m 644 "$out/liblanecast.a" "$prefix/lib/liblanecast.a"
ln -sf "liblanecast.so.$version" "$prefix/lib/liblanecast.so.$soversion"
ln -sf "liblanecast.so.$soversion" "$prefix/lib/liblanecast.so"

subst() {
  sed -e "s|@PREFIX@|$prefix|g" -e "s|@VERSION@|$version|g" -e "s|@SOVERSION@|$soversion|g" "$1" >"$2"
}
subst "$root/ffi/cmake/lanecast.pc.in" "$prefix/lib/pkgconfig/lanecast.pc"
subst "$root/ffi/cmake/lanecast-static.pc.in" "$prefix/lib/pkgconfig/lanecast-static.pc"
subst "$root/ffi/cmake/lanecastConfig.cmake.in" "$prefix/lib/cmake/lanecast/lanecastConfig.cmake"
subst "$root/ffi/cmake/lanecastConfigVersion.cmake.in" "$prefix/lib/cmake/lanecast/lanecastConfigVersion.cmake"
echo "installed lanecast $version (SONAME liblanecast.so.$soversion) under $prefix"
