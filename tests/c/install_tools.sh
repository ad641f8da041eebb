#!/usr/bin/env bash
# Installs what the C robustness tests (tests/test_c_robustness.py) and the report page test need on Debian 12,
# and nothing when it is all there already (a few probe compilations, well under a second):
#   gcc + libasan/libubsan  the robustness program and the ASan+UBSan libraries (build_fmu.py --sanitize)
#   clang                   the libFuzzer targets
#   libclang-rt-<N>-dev     libFuzzer and clang's ASan/UBSan runtimes (Debian 12 ships them apart from clang)
#   valgrind                the memory-error run of the robustness program
#   cmake                   fmpy's rebuild of an FMU from its sources (tests/test_source_rebuild.py)
#   gcc-mingw-w64-x86-64    the win64 DLLs (build_fmu.py) and the Windows test programs (tests/test_win64.py)
#   wine64, wine            running those programs on Linux (wine64: the 64-bit loader; wine: the `wine` command)
#   chromium                headless Chromium, which opens out/report.html (tests/test_report_html.py)
# Run as root (CI and the developer machines are), or with sudo available.
set -euo pipefail

have() { command -v "$1" >/dev/null 2>&1; }

probe_dir=$(mktemp -d)
trap 'rm -rf "$probe_dir"' EXIT
printf 'int main(void) { return 0; }\n' >"$probe_dir/main.c"
printf '#include <stddef.h>\n#include <stdint.h>\nint LLVMFuzzerTestOneInput(const uint8_t *d, size_t n);\nint LLVMFuzzerTestOneInput(const uint8_t *d, size_t n) { (void)d; (void)n; return 0; }\n' >"$probe_dir/fuzz.c"

gcc_ok() { have gcc && gcc -fsanitize=address,undefined "$probe_dir/main.c" -o "$probe_dir/gcc_asan" 2>/dev/null; }
fuzzer_ok() { have clang && clang -fsanitize=fuzzer,address,undefined "$probe_dir/fuzz.c" -o "$probe_dir/fuzz" 2>/dev/null; }

updated=0
install() {
    local sudo_cmd=()
    if [ "$(id -u)" -ne 0 ]; then
        if have sudo; then sudo_cmd=(sudo); else echo "install_tools.sh: not root and no sudo: install $*" >&2; exit 1; fi
    fi
    echo "install_tools.sh: installing $*"
    if [ "$updated" -eq 0 ]; then
        "${sudo_cmd[@]}" apt-get update -qq
        updated=1
    fi
    DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "$@" >/dev/null
}

missing=()
gcc_ok || missing+=(gcc libc6-dev)
have clang || missing+=(clang)
have valgrind || missing+=(valgrind)
have cmake || missing+=(cmake)  # fmpy's source-FMU rebuild (tests/test_source_rebuild.py)
have x86_64-w64-mingw32-gcc || missing+=(gcc-mingw-w64-x86-64)  # win64 binaries (tests/test_win64.py)
{ have wine && [ -x /usr/lib/wine/wine64 ]; } || missing+=(wine64 wine)
have chromium || missing+=(chromium)  # the report page in a browser (tests/test_report_html.py)
[ ${#missing[@]} -eq 0 ] || install "${missing[@]}"
if ! fuzzer_ok; then
    install "libclang-rt-$(clang -dumpversion | cut -d. -f1)-dev"
fi

gcc_ok || { echo "install_tools.sh: gcc cannot build with -fsanitize=address,undefined" >&2; exit 1; }
fuzzer_ok || { echo "install_tools.sh: clang cannot build with -fsanitize=fuzzer,address,undefined" >&2; exit 1; }
valgrind --version >/dev/null
x86_64-w64-mingw32-gcc --version >/dev/null
wine --version >/dev/null 2>&1
chromium --version >/dev/null 2>&1
echo "install_tools.sh: gcc with ASan/UBSan, clang with libFuzzer, valgrind, MinGW-w64, Wine and Chromium are ready"
