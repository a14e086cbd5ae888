#!/usr/bin/env bash
# Builds the RTDE parser fuzz target with clang (libFuzzer + ASan + UBSan) and runs it for
# a bounded time. Usage: hw/fuzz/run_rtde_fuzz.sh [seconds=60] [build-dir=build-fuzz]
# Exit status is non-zero when the fuzzer found a crash (the input is left in build-dir).
set -euo pipefail
cd "$(dirname "$0")/../.."
seconds=${1:-60}
out=${2:-build-fuzz}
mkdir -p "$out/rtde_corpus"
clang++ -std=c++17 -O1 -g -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined \
  -Ihw/include -Ikernels/include \
  hw/fuzz/rtde_parser_fuzz.cpp hw/src/ur/rtde_protocol.cpp -o "$out/rtde_parser_fuzz"
# Seeds: a few valid packages in the framing the controller sends.
printf '\x10\x00\x05V\x00\x02' > "$out/rtde_corpus/version"
printf '\x10\x00\x04S\x01\x00\x08U\x01\x00\x00\x00\x07' > "$out/rtde_corpus/coalesced"
printf '\x01\x00\x00\x0eM\x02hi\x03sim\x03' > "$out/rtde_corpus/text"
cd "$out"
./rtde_parser_fuzz -max_total_time="$seconds" -max_len=4096 -print_final_stats=1 rtde_corpus
