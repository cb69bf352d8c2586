"""Write a checkpoint's policy without its training state: ``python scripts/policy_file.py SRC DST``.

SRC is a checkpoint file or a run directory (its ``checkpoints/latest.pt``).  DST keeps the networks, the
normalisers and the metadata that ``rma eval``, ``rma play``, ``rma export``, ``--init-from`` and
``--teacher`` read, and drops the optimiser state and the best-checkpoint score (``TRAINING_STATE``): about a
third of the size, which is how the files under ``policies/`` and the warm starts a GPU call carries are kept.
A file so written cannot be resumed (``--resume`` needs the run directory's own ``latest.pt``).
"""

from __future__ import annotations

import sys

from rma.errors import RMAError
from rma.learn import checkpoint

TRAINING_STATE = ("optimizer", "best")  # what only --resume reads


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print("usage: python scripts/policy_file.py SRC DST", file=sys.stderr)
        return 2
    src, dst = argv
    try:
        payload = checkpoint.load(src)
        for key in (*TRAINING_STATE, "format", "version", "tensors_sha256"):  # save() writes the last three
            payload.pop(key, None)
        checkpoint.save(dst, payload)
    except (RMAError, OSError) as exc:
        print(f"policy_file: {exc}", file=sys.stderr)
        return 1
    print(f"policy_file: {src} -> {dst} ({payload['kind']}, iteration {payload['iteration']})")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
