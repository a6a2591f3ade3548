#!/usr/bin/env bash
# Fuzz smoke test for CI: builds the cargo-fuzz targets and runs each one for
# FUZZ_SMOKE_SECONDS (default 20) seconds, starting from the committed corpus.
# Exits non-zero when a target crashes (the input is left in
# fuzz/artifacts/<target>/). New corpus entries go to a scratch directory,
# so the committed corpus does not change.
#
# Toolchain: a nightly toolchain if rustup has one; otherwise the stable one
# with RUSTC_BOOTSTRAP=1 (which lets stable rustc take the -Z sanitizer flags
# cargo-fuzz passes; see fuzz/README.md); if neither works, the smoke test is
# skipped (exit 0) — the corpus replay test tests/tests/fuzz_corpus.rs still
# runs every committed input in `cargo test`.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")"

seconds="${FUZZ_SMOKE_SECONDS:-20}"
targets=(session_recording idiap_txt payload_validation)

if ! command -v rustup >/dev/null; then
    echo "fuzz smoke: skipped (no rustup)"
    exit 0
fi
if rustup toolchain list | grep -q nightly; then
    toolchain=(cargo +nightly)
    how="nightly"
else
    toolchain=(env RUSTC_BOOTSTRAP=1 cargo +stable)
    how="stable with RUSTC_BOOTSTRAP=1"
fi

if ! cargo fuzz --version >/dev/null 2>&1; then
    echo "fuzz smoke: installing cargo-fuzz"
    if ! cargo install cargo-fuzz --locked; then
        echo "fuzz smoke: skipped (cargo-fuzz could not be installed; the corpus replay test still runs)"
        exit 0
    fi
fi

# cargo-fuzz builds with one codegen unit unless told: 16 took 5 min 18 s
# instead of 6 min 4 s on a cold build, for about the same exec rate
# (fuzz/README.md). `run` must be given the same flags, or it builds again.
build_flags=(--codegen-units 16)

echo "fuzz smoke: building the targets ($how)"
if ! "${toolchain[@]}" fuzz build "${build_flags[@]}"; then
    if [ "$how" = "nightly" ]; then
        echo "fuzz smoke: the build failed" >&2
        exit 1
    fi
    echo "fuzz smoke: skipped (cargo fuzz does not build on $how; the corpus replay test still runs)"
    exit 0
fi

scratch="$(mktemp -d)"
trap 'rm -rf "$scratch"' EXIT
status=0
for target in "${targets[@]}"; do
    echo "fuzz smoke: $target for ${seconds}s"
    mkdir -p "$scratch/$target"
    # The first directory receives new inputs; the committed corpus is only read.
    if ! "${toolchain[@]}" fuzz run "${build_flags[@]}" "$target" "$scratch/$target" "corpus/$target" -- \
        -max_total_time="$seconds" -print_final_stats=1 2>"$scratch/$target.log"; then
        tail -n 60 "$scratch/$target.log" >&2
        echo "fuzz smoke: $target CRASHED; reproducer in fuzz/artifacts/$target/" >&2
        status=1
    else
        grep -E "DONE|^Done" "$scratch/$target.log" | tail -n 2
    fi
done
exit "$status"
