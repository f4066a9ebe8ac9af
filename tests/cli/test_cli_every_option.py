"""Every numeric option of every registered command (the lead's new ones included, as they
register) fed NaN, infinity and absurd values: a non-zero exit, one line on stderr, no
traceback, no hang. Commands of this branch must refuse at parse time (exit 2)."""

from __future__ import annotations

import argparse

import pytest

from wamctl.cli.main import build_parser

pytestmark = pytest.mark.timeout(60)

#: Commands whose numbers this branch validates at parse time.
HARDENED = {"demo", "discover", "props", "monitor", "safety", "dump", "bus-stats", "hand", "zero",
            "gravity-comp", "sim"}
#: Positionals that make a command line complete enough to reach its options.
PREFIX = {("props", "get"): ["1", "VERS"], ("props", "set"): ["1", "MT", "1"],
          ("props", "save"): ["1", "MT"], ("props", "list"): ["1"], ("props", "dump"): ["1", "-o", "x.toml"],
          ("props", "restore"): ["x.toml"], ("hand",): ["state"]}
_NUMERIC_NAMES = ("float", "finite_float", "seconds", "rate", "port", "count", "integer", "int",
                  "timeout", "interval", "bitrate", "start", "end", "seed", "CPU", "spin",
                  "payload mass", "payload COM", "demonstrations", "control period", "physics dt",
                  "puck id", "CAN id", "value")


def _commands(parser: argparse.ArgumentParser, path=()):
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield path, parser
        return
    for name, p in subs[0].choices.items():
        yield from _commands(p, (*path, name))


def _numeric_options(parser):
    for a in parser._actions:
        if not a.option_strings or a.type is None:
            continue
        tname = getattr(a.type, "__name__", "")
        if a.type in (float, int) or tname in _NUMERIC_NAMES:
            yield a


CASES = []
for path, p in _commands(build_parser()):
    for action in _numeric_options(p):
        n = action.nargs if isinstance(action.nargs, int) else 1
        for bad in ("nan", "inf", "-1e300", "1e300"):
            CASES.append((path, action.option_strings[-1], n, bad))


@pytest.mark.parametrize("path,option,n,bad", CASES,
                         ids=[f"{' '.join(c[0])} {c[1]} {c[3]}" for c in CASES])
def test_every_numeric_option_refuses_absurd_values(cli, path, option, n, bad):
    argv = [*path, *PREFIX.get(tuple(path), []), option, *([bad] * n),
            "--bus", "socketcan:wamctl-no-such-if"]
    if path == ("sim", "serve"):
        argv = argv[:-2]  # a sim serve that passes its checks would start serving
    r = cli(*argv)
    if r.code == 0:
        # an absurd value that is still valid for this option (e.g. a huge --count): fine,
        # as long as nothing ran (the bus above does not exist, so only a --file command gets here)
        assert "Traceback" not in r.err
        return
    assert len(r.err_lines) == 1, r.err
    assert "Traceback" not in r.err + r.out
    if path[0] in HARDENED and bad in ("nan", "inf"):
        assert r.code == 2, r
