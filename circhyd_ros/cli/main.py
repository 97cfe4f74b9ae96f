"""``circhyd``: one command for the package's tools; the node executables keep their names for ros2 run.

    circhyd run --engine ros --duration 5 --output runs/case1
    circhyd report runs/case1/run.mcap --output runs/case1
    circhyd COMMAND --help

The tools' former names (run_experiment, compare, report, reevaluate) still work in this release,
with a deprecation line on stderr: ``compare`` is ImageMagick's and ``report`` too generic to
own a place on a user's PATH.
"""
from __future__ import annotations

import argparse
import importlib
import sys
from typing import Any, Callable, NoReturn, Sequence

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
    "tune": "circhyd_ros.cli.tune",
    "write-defaults": "circhyd_ros.cli.write_defaults",
    "write-layout": "circhyd_ros.cli.write_layout",
}
#: Former console script -> its subcommand (kept for one release).
DEPRECATED: dict[str, str] = {"run_experiment": "run", "compare": "compare", "report": "report",
                              "reevaluate": "reevaluate"}


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (exit 2), without the usage block."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


def command_prog(module: str) -> str:
    """``circhyd COMMAND`` for the module (``__name__``) that :data:`COMMANDS` maps COMMAND to
    (``python -m`` runs it as ``__main__``: its spec names it)."""
    if module == "__main__":
        spec = getattr(sys.modules.get("__main__"), "__spec__", None)
        module = spec.name if spec is not None else module
    for command, name in COMMANDS.items():
        if name == module:
            return f"{PROG} {command}"
    raise KeyError(f"{module} is no {PROG} command")


def command_parser(module: str, description: str, **kwargs: Any) -> OneLineParser:
    """The argument parser of the command implemented by ``module`` (its ``__name__``): named
    ``circhyd COMMAND`` in usage, help and errors, one-line errors, ``description`` its first line."""
    return OneLineParser(prog=command_prog(module), description=description.strip().splitlines()[0], **kwargs)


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
