#!/usr/bin/env bash
# Builds the arlight APK: cargo-ndk links libmain.so with the NDK's clang, then the SDK's aapt2,
# zipalign and apksigner package it. Every step is a plain command, the same ones CI runs with
# Debian's packaging tools (.ci/android-check, mode `unlinked`).
#
#   android/build-apk.sh debug      signed debug APK (debuggable, the SDK's debug key)
#   android/build-apk.sh release    release APK signed with your key:
#                                   ARLIGHT_KEYSTORE=path ARLIGHT_KEY_ALIAS=alias
#                                   ARLIGHT_KEYSTORE_PASS=... (read by apksigner from the env)
#   android/build-apk.sh unlinked   CI on a machine without an NDK: manifest compiled, APK assembled,
#                                   aligned, signed with a throwaway key and verified, but with NO
#                                   native library in it: NOT runnable.
#
# Needs for debug/release: ANDROID_NDK_HOME (NDK r26+), ANDROID_HOME (SDK with build-tools 35+ for
# `zipalign -P 16`, and platforms/android-35), cargo-ndk (`cargo install cargo-ndk`), the Rust
# target (`rustup target add aarch64-linux-android`). Output: target/android-apk/.
#
# 16 KiB pages (Android 15+ devices): android/build.rs links libmain.so with
# `-C link-arg=-Wl,-z,max-page-size=16384` for Android targets, this script checks the ELF LOAD
# segments' alignment and stores the library uncompressed at a 16 KiB boundary (`zipalign -P 16`).
set -euo pipefail

mode=${1:-}
case "$mode" in
  debug|release|unlinked) ;;
  *) echo "usage: $0 debug|release|unlinked" >&2; exit 2 ;;
esac

here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/.." && pwd)"
out="${CARGO_TARGET_DIR:-$root/target}/android-apk"
stage="$out/stage-$mode"
rm -rf "$stage"
mkdir -p "$stage"
min_sdk=28
target_sdk=35
abi=arm64-v8a
triple=aarch64-linux-android

die() { echo "build-apk: $*" >&2; exit 1; }

# Packaging tools: the SDK's newest build-tools, else (unlinked mode only) Debian's.
tools=""
if [ -n "${ANDROID_HOME:-}" ] && [ -d "$ANDROID_HOME/build-tools" ]; then
  tools="$(ls -d "$ANDROID_HOME"/build-tools/* 2>/dev/null | sort -V | tail -n1)"
fi
tool() {
  if [ -n "$tools" ] && [ -x "$tools/$1" ]; then echo "$tools/$1";
  elif command -v "$1" >/dev/null; then command -v "$1";
  else die "$1 not found (SDK build-tools in \$ANDROID_HOME, or Debian: apt-get install $2)"; fi
}
AAPT2=$(tool aapt2 aapt)
ZIPALIGN=$(tool zipalign zipalign)
APKSIGNER=$(tool apksigner apksigner)

if [ "$mode" = unlinked ]; then
  # Debian's framework resources (API 29) resolve the manifest's android: attributes and theme.
  android_jar=/usr/share/android-framework-res/framework-res.apk
  [ -f "$android_jar" ] || die "$android_jar missing (apt-get install android-framework-res)"
else
  [ -n "${ANDROID_HOME:-}" ] || die "set ANDROID_HOME to the Android SDK"
  [ -n "${ANDROID_NDK_HOME:-}" ] || die "set ANDROID_NDK_HOME to the Android NDK"
  android_jar="$(ls -d "$ANDROID_HOME"/platforms/android-*/android.jar 2>/dev/null | sort -V | tail -n1)"
  [ -f "$android_jar" ] || die "no platforms/android-*/android.jar in $ANDROID_HOME"
  command -v cargo-ndk >/dev/null || die "cargo-ndk missing: cargo install cargo-ndk"

  echo "== cargo ndk: libmain.so for $abi (API $min_sdk), release profile"
  (cd "$root" && cargo ndk -t "$abi" -P "$min_sdk" -o "$stage/jniLibs" \
      build --release -p arlight-android)
  so="$stage/jniLibs/$abi/libmain.so"
  [ -f "$so" ] || die "cargo ndk produced no $so"
  readelf="$(ls "$ANDROID_NDK_HOME"/toolchains/llvm/prebuilt/*/bin/llvm-readelf 2>/dev/null | head -n1)"
  if [ -n "$readelf" ]; then
    if "$readelf" -lW "$so" | awk '$1 == "LOAD" && $NF != "0x4000" { bad = 1 } END { exit bad }'; then
      echo "   LOAD segments aligned to 16 KiB"
    else
      "$readelf" -lW "$so" | grep LOAD >&2
      die "libmain.so has LOAD segments not aligned to 16 KiB"
    fi
  fi
  mkdir -p "$stage/apk/lib/$abi"
  cp "$so" "$stage/apk/lib/$abi/"
fi

echo "== aapt2 link: AndroidManifest.xml against $(basename "$android_jar")"
link_flags=(-I "$android_jar" --manifest "$here/AndroidManifest.xml"
  --min-sdk-version "$min_sdk" --target-sdk-version "$target_sdk" -o "$stage/base.apk")
[ "$mode" = release ] || link_flags+=(--debug-mode)
"$AAPT2" link "${link_flags[@]}"

if [ -d "$stage/apk/lib" ]; then
  echo "== adding lib/$abi/libmain.so, stored uncompressed"
  python3 - "$stage/base.apk" "$stage/apk" <<'PY'
import os, sys, zipfile
apk, base = sys.argv[1], sys.argv[2]
with zipfile.ZipFile(apk, "a") as z:
    for d, _, files in os.walk(os.path.join(base, "lib")):
        for f in sorted(files):
            p = os.path.join(d, f)
            z.write(p, os.path.relpath(p, base), compress_type=zipfile.ZIP_STORED)
PY
fi

echo "== zipalign"
if "$ZIPALIGN" 2>&1 | grep -q -- "-P <pagesize_kb>"; then
  "$ZIPALIGN" -f -P 16 4 "$stage/base.apk" "$stage/aligned.apk"
  "$ZIPALIGN" -c -P 16 4 "$stage/aligned.apk"
  echo "   4-byte entries, shared objects at 16 KiB"
else
  [ "$mode" = unlinked ] || die "$ZIPALIGN has no -P (16 KiB pages): use SDK build-tools 35+"
  # Debian's zipalign (platform 10) knows only 4 KiB pages (-p); there is no library to align.
  "$ZIPALIGN" -f -p 4 "$stage/base.apk" "$stage/aligned.apk"
  "$ZIPALIGN" -c -p 4 "$stage/aligned.apk"
  echo "   4-byte entries (Debian zipalign: no -P 16; no shared object in this APK)"
fi

echo "== apksigner sign"
case "$mode" in
  debug)
    ks="${ANDROID_DEBUG_KEYSTORE:-$HOME/.android/debug.keystore}"
    if [ ! -f "$ks" ]; then
      mkdir -p "$(dirname "$ks")"
      keytool -genkeypair -keystore "$ks" -storepass android -alias androiddebugkey \
        -keypass android -keyalg RSA -keysize 2048 -validity 10000 \
        -dname "CN=Android Debug,O=Android,C=US" >/dev/null
    fi
    apk="$out/arlight-debug.apk"
    "$APKSIGNER" sign --ks "$ks" --ks-pass pass:android --ks-key-alias androiddebugkey \
      --min-sdk-version "$min_sdk" --out "$apk" "$stage/aligned.apk"
    ;;
  release)
    [ -n "${ARLIGHT_KEYSTORE:-}" ] && [ -n "${ARLIGHT_KEY_ALIAS:-}" ] && [ -n "${ARLIGHT_KEYSTORE_PASS:-}" ] \
      || die "release signing needs ARLIGHT_KEYSTORE, ARLIGHT_KEY_ALIAS and ARLIGHT_KEYSTORE_PASS"
    apk="$out/arlight-release.apk"
    "$APKSIGNER" sign --ks "$ARLIGHT_KEYSTORE" --ks-key-alias "$ARLIGHT_KEY_ALIAS" \
      --ks-pass env:ARLIGHT_KEYSTORE_PASS --min-sdk-version "$min_sdk" --out "$apk" "$stage/aligned.apk"
    ;;
  unlinked)
    # A throwaway key made here and now (openssl only: no keystore, no JDK needed).
    openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj "/CN=arlight CI throwaway key" \
      -keyout "$stage/key.pem" -out "$stage/cert.pem" 2>/dev/null
    openssl pkcs8 -topk8 -nocrypt -inform PEM -outform DER -in "$stage/key.pem" -out "$stage/key.pk8"
    apk="$out/arlight-UNLINKED-not-runnable.apk"
    "$APKSIGNER" sign --key "$stage/key.pk8" --cert "$stage/cert.pem" \
      --min-sdk-version "$min_sdk" --out "$apk" "$stage/aligned.apk"
    ;;
esac

echo "== apksigner verify"
"$APKSIGNER" verify --min-sdk-version "$min_sdk" -v "$apk" | grep -E "^Verifies|Scheme v[23]\): true"

echo "== aapt2 dump badging"
badging="$("$AAPT2" dump badging "$apk")"
echo "$badging" | grep -E "^package:|^sdkVersion|^targetSdkVersion|^uses-permission|^launchable-activity|vulkan|^native-code" || true
xml="$("$AAPT2" dump xmltree --file AndroidManifest.xml "$apk")"
grep -q 'android.app.lib_name' <<<"$xml" && grep -q '"main"' <<<"$xml" \
  || die "the manifest does not name lib_name \"main\""
grep -q "hasCode.*=false" <<<"$xml" || die "the manifest does not say hasCode=false"

if [ "$mode" = unlinked ]; then
  if grep -q "^native-code" <<<"$badging"; then die "an unlinked APK should hold no native code"; fi
  echo
  echo "$apk"
  echo "NOT runnable: no native library linked (no NDK on this machine)."
  echo "Verified: manifest compiles against the framework resources (API 29), APK assembled,"
  echo "zip-aligned (4 KiB pages), signed (APK signature scheme v3) and verified."
else
  grep -q "^native-code: '$abi'" <<<"$badging" || die "the APK holds no $abi library"
  echo
  echo "$apk ($mode, libmain.so for $abi linked with the NDK)"
  echo "install: adb install -r $apk"
fi
