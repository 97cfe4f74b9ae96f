"""Make a recording whose recorder was killed whole again (summary and indexes), as ros2 bag reindex does.

    circhyd reindex runs/case1/run.mcap

Every complete chunk's messages are kept (log and publish time, sequence numbers), the file
is rewritten with its summary, chunk and message indexes and final ``rosbag2`` record, and
``metadata.yaml`` is written beside it, so that seeking readers, ``ros2 bag info`` and
``rosbags`` open it.  It prints how many messages it recovered per topic and what it dropped
(the cut-off tail, damaged chunks).  The original is kept as ``run.mcap.damaged`` (``--no-backup``:
not kept).  A complete file is left as it is.  Exit status 1 for a file it cannot repair.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from circhyd_ros.cli.main import command_parser, command_prog
from circhyd_ros.bag.reader import BagReadError
from circhyd_ros.bag.reindex import BACKUP_SUFFIX, reindex
from circhyd_ros.bag.writer import BagError

PROG = command_prog(__name__)


def parse_args(argv=None) -> argparse.Namespace:
    parser = command_parser(__name__, __doc__)
    parser.add_argument("recording", type=Path, metavar="RUN.mcap",
                        help="the recording (or a bag directory holding one .mcap file)")
    parser.add_argument("--output", type=Path, default=None, metavar="FILE.mcap",
                        help="write the repaired recording here instead of replacing the original")
    parser.add_argument("--no-backup", action="store_true",
                        help=f"do not keep the original as NAME.mcap{BACKUP_SUFFIX}")
    return parser.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        result = reindex(args.recording, args.output, backup=not args.no_backup)
    except (BagError, BagReadError) as exc:
        print(f"reindex: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"reindex: cannot rewrite {args.output or args.recording}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    print(result.describe())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
