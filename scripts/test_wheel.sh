#!/usr/bin/env bash
# Test the built wheel as a user gets it: for each Python (default 3.10 3.12 3.13)
# make a fresh venv, hide every Rust toolchain from PATH, `pip install` the wheel
# (binary dependencies only, no source build), then run `import gdil`, the kernel
# parity smoke test (scripts/wheel_smoke.py) and `gdil demo`, timing each step.
#
# usage: scripts/test_wheel.sh [WHEEL]   (default: the newest dist/gdil-*.whl)
#   GDIL_WHEEL_PYTHONS="3.10 3.12 3.13"  versions to test (pyenv's, else pythonX.Y on PATH;
#                                        a version not found is reported as SKIP, none found fails)
#   GDIL_WHEEL_KEEP=1                    keep the venvs and demo output (printed path)
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
wheel=${1:-$(ls -t "$repo"/dist/gdil-*.whl 2>/dev/null | head -1 || true)}
[ -n "$wheel" ] && [ -f "$wheel" ] || { echo "test_wheel: no wheel (run make wheel first)" >&2; exit 2; }
wheel=$(cd "$(dirname "$wheel")" && pwd)/$(basename "$wheel")
case $(basename "$wheel") in
    *-cp310-abi3-manylinux_2_*_x86_64*.whl | *-cp310-abi3-manylinux201*_x86_64*.whl) ;;
    *) echo "test_wheel: $(basename "$wheel") is not a cp310-abi3 manylinux wheel" >&2; exit 1 ;;
esac

work=$(mktemp -d)
if [ -z "${GDIL_WHEEL_KEEP:-}" ]; then trap 'rm -rf "$work"' EXIT; else echo "test_wheel: keeping $work"; fi

# PATH without any directory that holds cargo, rustc or rustup.
clean_path=
IFS=: read -ra dirs <<<"$PATH"
for d in "${dirs[@]}"; do
    [ -x "$d/cargo" ] || [ -x "$d/rustc" ] || [ -x "$d/rustup" ] && continue
    clean_path=${clean_path:+$clean_path:}$d
done

find_python() {
    local v=$1 p
    for p in /root/.pyenv/versions/"$v".*/bin/python"$v" "${PYENV_ROOT:-$HOME/.pyenv}"/versions/"$v".*/bin/python"$v"; do
        [ -x "$p" ] && { echo "$p"; return; }
    done
    command -v "python$v"
}

echo "test_wheel: $(basename "$wheel")"
status=0 tested=0
for v in ${GDIL_WHEEL_PYTHONS:-3.10 3.12 3.13}; do
    if ! py=$(find_python "$v"); then
        printf '  %-6s SKIP: no Python %s here (pyenv install %s)\n' "$v" "$v" "$v"
        continue
    fi
    tested=$((tested + 1))
    venv=$work/venv-$v
    (
        set -euo pipefail
        cd "$work"  # never import gdil from a source tree
        unset PYTHONPATH CARGO_HOME RUSTUP_HOME VIRTUAL_ENV
        export PATH=$venv/bin:$clean_path MUJOCO_GL=${MUJOCO_GL:-egl}
        step() {  # step NAME CMD...: run, time, and on failure show the log
            local t0=$SECONDS
            if "${@:2}" >"$work/$v-$1.log" 2>&1; then
                printf '  %-6s %-8s ok    %4ds\n' "$v" "$1" $((SECONDS - t0))
            else
                printf '  %-6s %-8s FAIL  %4ds (log below)\n' "$v" "$1" $((SECONDS - t0))
                tail -n 30 "$work/$v-$1.log"
                return 1
            fi
        }
        "$py" -m venv "$venv"
        if command -v cargo >/dev/null || command -v rustc >/dev/null; then
            echo "test_wheel: a Rust toolchain is still on PATH" >&2
            exit 1
        fi
        # `|| exit 1` on each step: set -e does not act inside a subshell
        # whose status is tested by `||` below.
        step install pip install --only-binary=:all: "$wheel" || exit 1
        step import python -c "import gdil, sys; assert gdil.__file__.startswith(sys.prefix), gdil.__file__; print(gdil.__version__, gdil._core.__file__)" || exit 1
        step parity python "$repo/scripts/wheel_smoke.py" || exit 1
        # the venv's own console script (another gdil may be on PATH)
        step demo "$venv/bin/gdil" demo --out "$work/demo-$v" || exit 1
        test -s "$work/demo-$v/joints.png" || { echo "  $v: gdil demo wrote no plots" >&2; exit 1; }
    ) || status=1
done
[ $tested -gt 0 ] || { echo "test_wheel: no Python to test with" >&2; status=1; }
[ $status -eq 0 ] && echo "test_wheel: ok ($tested Python versions)" || echo "test_wheel: FAILED" >&2
exit $status
