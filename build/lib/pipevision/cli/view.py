"""`pipevision view`: open or verify a saved rerun recording."""

from __future__ import annotations

import argparse

from pipevision.cli import args as types


def add(sub: argparse._SubParsersAction) -> None:
    """Declare `view`."""
    p = sub.add_parser("view", help="open a saved rerun recording (.rrd)")
    p.add_argument("file", help="the .rrd file")
    p.add_argument("--web", action="store_true", help="serve a web viewer instead of a window")
    p.add_argument("--port", type=types.web_port, default=None,
                   help="web viewer port (1-65534; gRPC takes the next one)")  # fmt: skip
    p.add_argument("--host", default="127.0.0.1",
                   help="address the web viewer binds (default 127.0.0.1: this machine only; "
                   "0.0.0.0 lets anyone on the network read the recording)")  # fmt: skip
    p.add_argument("--verify", action="store_true", help="only check it (rerun rrd verify)")
    p.set_defaults(run=run, parser=p)


def run(args: argparse.Namespace) -> int:
    """Verify (exit 1 when it fails) or open the recording."""
    from pipevision.io.rerun.view import verify_recording, view_recording

    if args.verify:
        ok, text = verify_recording(args.file)
        print(text.splitlines()[-1] if text else ("ok" if ok else "failed"))
        return 0 if ok else 1
    return view_recording(args.file, web=args.web, port=args.port, host=args.host)
