"""``circhyd``: one command for the package's tools; the node executables keep their names for ros2 run.

    circhyd run --engine ros --duration 5 --output runs/case1
    circhyd report runs/case1/run.mcap --output runs/case1
    circhyd COMMAND --help

The tools' former names (run_experiment, compare, report, reevaluate) still work in this release,
with a deprecation line on stderr: ``compare`` is ImageMagick's and ``report`` too generic to
own a place on a user's PATH.
"""
from __future__ import annotations

import importlib
import sys
from typing import Callable, Sequence

PROG = "circhyd"
DESCRIPTION = "The circhyd_ros tools: experiments, comparisons, reports, re-evaluation, generated files."
#: Subcommand -> the module whose ``main(argv)`` runs it (its docstring's first line is its help).
COMMANDS: dict[str, str] = {
    "run": "circhyd_ros.cli.run_experiment",
    "compare": "circhyd_ros.cli.compare",
    "report": "circhyd_ros.cli.report",
    "reevaluate": "circhyd_ros.cli.reevaluate",
    "reindex": "circhyd_ros.cli.reindex",
    "robustness": "circhyd_ros.cli.robustness",
    "write-defaults": "circhyd_ros.cli.write_defaults",
    "write-layout": "circhyd_ros.cli.write_layout",
}
#: Former console script -> its subcommand (kept for one release).
DEPRECATED: dict[str, str] = {"run_experiment": "run", "compare": "compare", "report": "report",
                              "reevaluate": "reevaluate"}


def _command_main(command: str) -> Callable[[Sequence[str] | None], int]:
    return importlib.import_module(COMMANDS[command]).main


def summary(command: str) -> str:
    """The first line of the command module's docstring."""
    doc = importlib.import_module(COMMANDS[command]).__doc__ or ""
    return doc.strip().splitlines()[0] if doc.strip() else ""


def usage() -> str:
    width = max(map(len, COMMANDS))
    lines = [f"usage: {PROG} COMMAND [ARGS...]   ({PROG} COMMAND --help for its options)", "",
             DESCRIPTION, "", "commands:"]
    lines += [f"  {name:<{width}}  {summary(name)}" for name in COMMANDS]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``circhyd``: dispatch ``argv[0]`` to its command with the rest."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print(usage(), file=sys.stdout if args else sys.stderr)
        return 0 if args else 2
    command, rest = args[0], args[1:]
    if command not in COMMANDS:
        print(f"{PROG}: unknown command {command!r} (choose from {', '.join(COMMANDS)})", file=sys.stderr)
        return 2
    return _command_main(command)(rest)


def _deprecated(old: str) -> Callable[[], int]:
    new = DEPRECATED[old]

    def entry_point() -> int:
        print(f"{old}: deprecated, use '{PROG} {new}' (the name {old} goes in the next release)",
              file=sys.stderr, flush=True)
        return _command_main(new)(sys.argv[1:])
    entry_point.__name__ = f"{old}_deprecated"
    entry_point.__doc__ = f"Console script ``{old}``: ``{PROG} {new}`` with a deprecation line."
    return entry_point


run_experiment_deprecated = _deprecated("run_experiment")
compare_deprecated = _deprecated("compare")
report_deprecated = _deprecated("report")
reevaluate_deprecated = _deprecated("reevaluate")


if __name__ == "__main__":
    sys.exit(main())
