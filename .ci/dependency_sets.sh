#!/usr/bin/env bash
# One of CI's dependency sets, runnable alone (`make test-newest`, `make test-lowest`, `make test-wheel`):
#
#   newest  Python 3.13 with the newest versions pyproject.toml's ranges allow, and the newest
#           PyOpenGL where pyrender's pin cannot draw textures (requirements/overrides.txt)  (.venv-newest)
#   lowest  Python 3.10 with `uv pip install --resolution lowest-direct`: the lowest version of
#           every direct requirement, the test extras' included                 (.venv-lowest)
#   wheel   build the wheel, install it (not editable) with pip into a fresh venv and run it
#           from outside the checkout                                           (.venv-wheel)
#
# newest and lowest run SUBSET (info, apply --check, render, the corpus, the dependency
# boundaries, the formats through trimesh, --version and doctor) rather than the whole suite, to keep .ci/run short on a 2-core machine; files
# that are not in this checkout are left out, and no test run at all is a failure.
# Each venv is made afresh. Interpreters: PYTHON_NEWEST / PYTHON_LOWEST, else python3.13 /
# python3.10 on PATH, else pyenv's; the wheel's: PYTHON_WHEEL, else python3.
# uv: $UV, else the lock's (.venv/bin/uv), else uv on PATH.
set -euo pipefail
cd "$(dirname "$0")/.."
REPO=$PWD
export UV_PYTHON_DOWNLOADS=never

SUBSET=(
    tests/test_info.py tests/test_check.py tests/test_apply_corpus.py tests/test_render.py
    tests/test_manifold.py tests/test_manifold_adapter.py tests/test_dependency_boundaries.py
    tests/test_hostile.py tests/test_api.py tests/test_textnum.py tests/test_compare.py
    tests/test_trimesh_formats.py tests/test_doctor.py tests/test_gltf_scene.py
    tests/test_edge_topology.py tests/test_plain_obj.py tests/test_streamed_stl_reading.py
    tests/test_info_streamed.py tests/test_side_by_side.py
)
#: What the set's install line shows (the run-time dependencies and the test tools that matter).
SHOWN="numpy trimesh manifold3d openimageio pyrender pyopengl click orjson lxml scipy pytest hypothesis dask"

die() { echo "rotcli CI: $*" >&2; exit 1; }

find_python() {  # find_python 3.13 OVERRIDE: the path of a Python of that minor version
    local want=$1 override=$2 candidate
    if [[ -n $override ]]; then
        echo "$override"
        return
    fi
    for candidate in "python$want" "${PYENV_ROOT:-$HOME/.pyenv}"/versions/"$want".*/bin/python; do
        if "$candidate" -c "import sys; sys.exit(f'{sys.version_info[0]}.{sys.version_info[1]}' != '$want')" \
            >/dev/null 2>&1; then
            command -v "$candidate"
            return
        fi
    done
    die "no Python $want found (python$want on PATH or pyenv's versions/$want.*)"
}

find_uv() {
    if [[ -n ${UV:-} ]]; then
        echo "$UV"
    elif [[ -x .venv/bin/uv ]]; then
        echo "$REPO/.venv/bin/uv"
    elif command -v uv >/dev/null; then
        command -v uv
    else
        die "uv not found: run 'make test' first (the lock installs uv into .venv) or 'pip install uv'"
    fi
}

show_versions() {  # show_versions VENV LABEL
    "$1/bin/python" - "$2" $SHOWN <<'EOF'
import importlib.metadata as md, platform, sys
found = []
for name in sys.argv[2:]:
    try:
        found.append(f"{name} {md.version(name)}")
    except md.PackageNotFoundError:
        pass
print(f"rotcli CI: set '{sys.argv[1]}' on Python {platform.python_version()}: " + ", ".join(found))
EOF
}

run_subset() {  # run_subset VENV
    local files=() file
    for file in "${SUBSET[@]}"; do
        [[ -e $file ]] && files+=("$file")
    done
    ((${#files[@]})) || die "none of the subset's test files is here"
    [[ -f node_modules/.installed ]] || make -s node_modules/.installed
    # any exit but 0 fails the set: 5 (no tests collected) as well as failures
    "$1/bin/python" -m pytest -q -n 2 --dist loadgroup -p no:cacheprovider "${files[@]}"
}

dependency_set() {  # dependency_set NAME PYTHON [uv pip install options]
    local name=$1 python=$2 venv=".venv-$1" uv
    shift 2
    uv=$(find_uv)
    "$uv" venv -q --clear -p "$python" "$venv"
    "$uv" pip install -q -p "$venv/bin/python" "$@" -e '.[test]' --config-setting editable_mode=compat
    show_versions "$venv" "$name"
    run_subset "$venv"
}

wheel_set() {
    local python uv wheels venv="$REPO/.venv-wheel" work
    python=${PYTHON_WHEEL:-$(command -v python3)}
    uv=$(find_uv)
    rm -rf build/wheel
    "$uv" build -q --wheel --out-dir build/wheel .
    wheels=(build/wheel/rotcli-*.whl)
    ((${#wheels[@]} == 1)) && [[ -f ${wheels[0]} ]] || die "expected one wheel in build/wheel, found: ${wheels[*]}"
    # The name list read whole (a listing piped into `grep -q` dies of SIGPIPE when grep stops early).
    "$python" -c 'import sys, zipfile; sys.exit("rotcli/py.typed" not in zipfile.ZipFile(sys.argv[1]).namelist())' \
        "${wheels[0]}" || die "${wheels[0]} has no rotcli/py.typed"
    rm -rf "$venv"
    "$python" -m venv "$venv"
    # as a user would install it: pip, the wheel's own requirements, the newest versions they allow
    "$venv/bin/python" -m pip install -q --disable-pip-version-check "${wheels[0]}"
    "$venv/bin/python" -m pip check
    show_versions "$venv" wheel
    work=$(mktemp -d)
    trap 'rm -rf "$work"' RETURN
    (
        cd "$work"
        unset PYTHONPATH
        location=$("$venv/bin/python" -c 'import rotcli; print(rotcli.__file__)')
        [[ $location == "$venv"/* ]] || die "rotcli imported from $location, not from the wheel's venv"
        "$venv/bin/rotcli" --version
        matrix=$("$venv/bin/rotcli" matrix y:90)
        [[ $matrix == $'0 0 1 0\n0 1 0 0\n-1 0 0 0\n0 0 0 1' ]] || die "rotcli matrix y:90 printed: $matrix"
        "$venv/bin/rotcli" apply "$REPO/sample_meshes/bracket.obj" -r zup-to-yup -o out/bracket-yup.obj --check
        [[ -s out/bracket-yup.obj ]] || die "apply --check wrote no out/bracket-yup.obj"
    )
    echo "rotcli CI: ${wheels[0]} installs and runs outside the checkout"
}

case ${1:-} in
    # the override gives Python 3.13 a PyOpenGL that can draw textures (pyrender pins 3.1.0; README Install)
    newest) dependency_set newest "$(find_python 3.13 "${PYTHON_NEWEST:-}")" --override requirements/overrides.txt ;;
    lowest) dependency_set lowest "$(find_python 3.10 "${PYTHON_LOWEST:-}")" --resolution lowest-direct ;;
    wheel) wheel_set ;;
    *) die "usage: $0 newest|lowest|wheel" ;;
esac
