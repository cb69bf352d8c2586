"""Write a checkpoint's policy without its training state: ``python scripts/policy_file.py SRC DST``.

SRC is a checkpoint file or a run directory (its ``checkpoints/latest.pt``); DST is what
:func:`rma.learn.checkpoint.policy_only` keeps: everything ``rma eval``, ``rma play``, ``rma export``,
``--init-from`` and ``--teacher`` read, about a third of the size.  That is how the files under ``policies/``
and the warm starts a GPU call carries are made.  DST cannot be resumed.
"""

from __future__ import annotations

import sys

from rma.errors import RMAError
from rma.learn import checkpoint


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print("usage: python scripts/policy_file.py SRC DST", file=sys.stderr)
        return 2
    src, dst = argv
    try:
        payload = checkpoint.policy_only(checkpoint.load(src))
        checkpoint.save(dst, payload)
    except (RMAError, OSError) as exc:
        print(f"policy_file: {exc}", file=sys.stderr)
        return 1
    print(f"policy_file: {src} -> {dst} ({payload['kind']}, iteration {payload['iteration']})")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
