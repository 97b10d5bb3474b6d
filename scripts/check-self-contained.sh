#!/usr/bin/env bash
# Fails when a tracked file refers to something outside the repository that a user who clones it
# does not have: design notes (DESIGN.md), the ../shared/ folder (the paper's sources), or an
# absolute path of a development machine (/work/...). Cite docs/ sections or the paper by its
# reference instead (docs/mathematics.md; CITATION.cff). The result files under results/ are
# exempt from the /work/ rule only: they record the paths of the run that wrote them.
#
#   bash scripts/check-self-contained.sh [SOURCE_DIR]     (ctest: self_contained_repository)
set -euo pipefail
cd "${1:-$(dirname "$0")/..}"
if ! git rev-parse --git-dir > /dev/null 2>&1; then
  echo "check-self-contained: not a git checkout, nothing to check"
  exit 0
fi
self=scripts/check-self-contained.sh
status=0
# -I: text files only; the patterns are extended regular expressions.
if git grep -n -I -E 'DESIGN\.md|\.\./shared|shared/paper|/work/shared' -- . ":(exclude)$self"; then
  status=1
fi
if git grep -n -I -E '/work/' -- . ":(exclude)$self" ':(exclude)results/'; then
  status=1
fi
if [ $status -ne 0 ]; then
  echo "check-self-contained: the lines above refer to files outside the repository" >&2
  exit 1
fi
echo "check-self-contained: no tracked file refers to a path outside the repository"
