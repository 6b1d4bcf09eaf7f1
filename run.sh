#!/usr/bin/env bash
# pmps entry point. First use installs what is missing (Debian packages; idempotent, quick when
# present), then:
#   ./run.sh                     run cases/dam_break.toml on 2 ranks -> results/dam_break.h5 + .png
#   ./run.sh test [pytest args]  the whole test suite (what CI runs); --quick: tests/unit and the
#                                quick tests/mpi (under 2 minutes), without tests/validation
#   ./run.sh validate            the fine validations (resolutions CI cannot afford; minutes each)
#   ./run.sh mutants [NAME ...]  apply each deliberate error of tests/mutants/mutants.toml to a copy
#                                and check that the tests listed for it fail (--list: the list)
#   ./run.sh run CASE [--np P] [--out F] [--end-time S] [--set k=v ...] [-petsc_option ...]
#   ./run.sh bench               benchmark table -> bench/results.md
#   ./run.sh shell               a shell with the environment set (then: mpiexec -n 2 python3 -m pmps ...)
#   ./run.sh CMD ...             any other pmps command (info, preview, new, plot, animate) without mpiexec
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
cd "$here"

# --- environment ------------------------------------------------------------------------------
# Debian's python3-petsc4py lives under PETSC_DIR; other installs (pip, conda) find their own.
if [ -z "${PETSC_DIR:-}" ]; then
  for d in /usr/lib/petscdir/petsc*/x86_64-linux-gnu-real /usr/lib/petscdir/petsc*/*-linux-gnu-real; do
    [ -d "$d" ] && export PETSC_DIR="$d" && break
  done
fi
export PYTHONPATH="$here${PYTHONPATH:+:$PYTHONPATH}"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
export OMPI_MCA_rmaps_base_oversubscribe=1          # more ranks than cores is allowed (tests use 3, 4)
export OMPI_MCA_btl_vader_single_copy_mechanism=none  # containers often forbid CMA
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1     # MPI ranks are the parallelism
# Numba caches a kernel by its own file, yet kernels compile in the helpers of pmps/core (vector,
# kernel): one cache per version of pmps/core, so that an edit there reaches every kernel
core_key="$(cat "$here"/pmps/core/*.py 2>/dev/null | cksum | cut -d' ' -f1)"
export NUMBA_CACHE_DIR="${NUMBA_CACHE_DIR:-$here/.numba_cache/$core_key}"
export MPLBACKEND=Agg

have_stack() {
  "$1" -c 'import numpy, numba, mpi4py, h5py, matplotlib, pytest, tomllib; import pmps.parallel.petsc' >/dev/null 2>&1 \
    && command -v mpiexec >/dev/null 2>&1
}

PY="${PMPS_PYTHON:-}"
if [ -z "$PY" ]; then
  if [ -x /usr/bin/python3 ] && have_stack /usr/bin/python3; then PY=/usr/bin/python3
  elif command -v python3 >/dev/null && have_stack "$(command -v python3)"; then PY="$(command -v python3)"
  elif command -v apt-get >/dev/null 2>&1; then
    echo "pmps: installing Debian packages (once; under a minute) ..." >&2
    SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    export DEBIAN_FRONTEND=noninteractive
    $SUDO apt-get update -qq >/dev/null
    $SUDO apt-get install -y -qq --no-install-recommends python3 python3-numpy python3-numba \
      python3-mpi4py python3-petsc4py python3-h5py-mpi python3-matplotlib python3-pytest \
      openmpi-bin ffmpeg >/dev/null
    for d in /usr/lib/petscdir/petsc*/*-linux-gnu-real; do [ -d "$d" ] && export PETSC_DIR="$d" && break; done
    PY=/usr/bin/python3
    have_stack "$PY" || { echo "pmps: the installed stack does not import; see README 'Installing'" >&2; exit 1; }
  else
    echo "pmps: need numpy, numba, mpi4py, petsc4py, h5py, matplotlib, pytest and mpiexec (see README); ffmpeg for .mp4 movies" >&2
    exit 1
  fi
fi
export PMPS_PYTHON="$PY"

np=2
cmd="${1:-default}"
[ $# -gt 0 ] && shift

case "$cmd" in
  default)
    mkdir -p results
    mpiexec --quiet -n "$np" "$PY" -m pmps run cases/dam_break.toml --out results/dam_break.h5 "$@"
    "$PY" -m pmps plot results/dam_break.h5 -o results/dam_break.png
    echo "pmps: wrote results/dam_break.h5 (open results/dam_break.xmf in ParaView) and results/dam_break.png"
    ;;
  test)
    exec "$PY" -m pytest -q "$@"
    ;;
  mutants)
    exec "$PY" tests/mutants/run.py "$@"
    ;;
  validate)
    # the fine validations: resolutions CI cannot afford (tables in results/tests/)
    exec "$PY" -m pytest -q --fine -m fine -s "$@" tests/validation
    ;;
  run)
    args=()
    while [ $# -gt 0 ]; do
      case "$1" in
        --np) np="${2-}"; [ $# -ge 2 ] && shift 2 || { np=""; shift; } ;;
        --np=*) np="${1#--np=}"; shift ;;
        *) args+=("$1"); shift ;;
      esac
    done
    case "$np" in
      ''|*[!0-9]*) np_ok=0 ;;
      *) np_ok=$(( 10#$np >= 1 )) ;;
    esac
    if [ "$np_ok" != 1 ]; then
      echo "pmps: error: run.sh run: --np ${np:-needs a value}: the number of ranks must be a whole number >= 1" >&2
      exit 2
    fi
    exec mpiexec --quiet -n "$np" "$PY" -m pmps run "${args[@]}"
    ;;
  bench)
    exec "$PY" -m pmps bench "$@"
    ;;
  shell)
    echo "pmps environment: python is $PY; try: mpiexec -n 2 $PY -m pmps run cases/dam_break.toml -ksp_monitor" >&2
    exec "${SHELL:-bash}" -i
    ;;
  env)
    echo "export PETSC_DIR=${PETSC_DIR:-} PYTHONPATH=$PYTHONPATH OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1 OMPI_MCA_btl_vader_single_copy_mechanism=none OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 NUMBA_CACHE_DIR=$NUMBA_CACHE_DIR MPLBACKEND=Agg PMPS_PYTHON=$PY"
    ;;
  *)
    exec "$PY" -m pmps "$cmd" "$@"
    ;;
esac
