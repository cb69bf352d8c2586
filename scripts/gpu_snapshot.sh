#!/usr/bin/env bash
# Pack a commit's code (default HEAD) into .gpu/tree.tar, so a device call runs exactly that commit even while the
# work tree has uncommitted edits.  Run dirs or resume tarballs named on the command line travel inside it (a run
# dir without its numbered checkpoints); committed run dirs come from the work tree, so need not be named.
#   bash scripts/gpu_snapshot.sh [COMMIT] [runs/x-teacher.tgz | runs/DIR ...]
#   run(carry=[".whl", ".whl_src", ".gpu"], command="bash .gpu/run.sh STEPS='...' EXTRA='...'")
set -euo pipefail
cd "$(dirname "$0")/.."
commit="${1:-HEAD}"; shift || true
mkdir -p .gpu
grep -qx '/.gpu/' .git/info/exclude 2>/dev/null || echo '/.gpu/' >>.git/info/exclude
git archive --format=tar -o .gpu/tree.tar "$commit" rewardspec rma scripts specs bench pyproject.toml
if [ "$#" -gt 0 ]; then tar rf .gpu/tree.tar --exclude="checkpoints/model_*.pt" "$@"; fi
short="$(git rev-parse --short "$commit")"
cat >.gpu/run.sh <<RUN
#!/usr/bin/env bash
# Unpack the snapshot of $short with the carried wheels and run scripts/gpu_session.sh there; arguments are
# NAME=VALUE environment settings (STEPS, EXTRA).
set -euo pipefail
rm -rf /tmp/tree && mkdir -p /tmp/tree && tar xf .gpu/tree.tar -C /tmp/tree
cp -r .whl .whl_src /tmp/tree/
if [ -d .whl_peer ]; then cp -r .whl_peer /tmp/tree/; fi  # the peer step's brax wheels, when carried
if [ -d runs ]; then cp -rn runs /tmp/tree/; fi  # committed run dirs travel in the work tree (the snapshot's win)
cd /tmp/tree && env COMMIT=$short OUT="\$OUT" "\$@" bash scripts/gpu_session.sh
RUN
du -sh .gpu/tree.tar; echo "snapshot of $short in .gpu/"
# The device call copies the tracked and untracked-not-ignored files plus the carry, 64 MiB in all: say so before
# the call is refused.
tree_bytes="$( { git ls-files -z; git ls-files -z --others --exclude-standard; } | xargs -0 stat -c %s 2>/dev/null \
  | awk '{s += $1} END {print s + 0}')"
carry_bytes="$(du -sbc .whl .whl_src .gpu 2>/dev/null | tail -1 | cut -f1)"
total_mib=$(( (tree_bytes + carry_bytes) / 1048576 ))
echo "device call: ${total_mib} MiB of 64 (tree $(( tree_bytes / 1048576 )), .whl .whl_src .gpu $(( carry_bytes / 1048576 )))"
if [ "$total_mib" -ge 64 ]; then
  echo "gpu_snapshot: over the 64 MiB a device call takes; move large tracked files (docs/*.gif, checkpoints) aside" >&2
  exit 1
fi
