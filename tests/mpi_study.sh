#!/bin/sh
# A study under MPI (2 processes on however many cores) writes runs.csv and summary.csv
# byte-identical to the same study in one process; a failed run still fails every rank.
# Usage: mpi_study.sh MPIEXEC GPMPC SCENARIO_DIR
set -eu
mpiexec=$1 gpmpc=$2 scenarios=$3
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
"$mpiexec" -n 2 --oversubscribe "$gpmpc" run "$scenarios/good_study.xml" --runs 6 \
  --sweep noise.sigma1=0.2,0.5 -o "$dir/mpi" > "$dir/mpi.out"
grep -q "study spread over 2 MPI processes" "$dir/mpi.out" || { echo "not run over MPI:"; cat "$dir/mpi.out"; exit 1; }
"$gpmpc" run "$scenarios/good_study.xml" --runs 6 --sweep noise.sigma1=0.2,0.5 --jobs 1 -o "$dir/one" > /dev/null
for f in runs.csv summary.csv study.txt; do
  cmp "$dir/mpi/$f" "$dir/one/$f" || { echo "$f differs between MPI and one process"; exit 1; }
done
# timing.csv has the same rows (its values are wall times).
[ "$(cut -d, -f1-2 "$dir/mpi/timing.csv")" = "$(cut -d, -f1-2 "$dir/one/timing.csv")" ] || { echo "timing.csv rows differ"; exit 1; }
# Failed runs fail the job: exit code 2, as in one process.
set +e
"$mpiexec" -n 2 --oversubscribe "$gpmpc" run "$scenarios/fail_solver.xml" --runs 3 -o "$dir/fail" > /dev/null 2>&1
code=$?
set -e
[ "$code" -eq 2 ] || { echo "a study whose runs all fail exited $code under MPI, expected 2"; exit 1; }
# --shard under MPI is refused: the ranks share the runs already.
set +e
"$mpiexec" -n 2 --oversubscribe "$gpmpc" run "$scenarios/good_study.xml" --runs 2 --shard 0/2 -o "$dir/shard" \
  > "$dir/shard.out" 2>&1
code=$?
set -e
[ "$code" -eq 1 ] || { echo "--shard under MPI exited $code, expected 1"; exit 1; }
grep -q "under MPI the ranks share the runs already" "$dir/shard.out" || { echo "no --shard message:"; cat "$dir/shard.out"; exit 1; }
echo "MPI study identical to one process"
