"""Run logs: ``inspect``, ``view``, ``replay``."""

from __future__ import annotations

import json

from rich.table import Table

from suites.harness.cli.common import check_writable, err, fmt, out, progress_bars


def register(sub) -> None:
    p = sub.add_parser("inspect", help="channels, counts, time range, metadata and metrics of a run log")
    p.add_argument("log", metavar="LOG.mcap")
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    p.set_defaults(func=cmd_inspect)

    p = sub.add_parser("view", help="convert a run log to a Rerun recording with a blueprint and open the viewer")
    p.add_argument("log", metavar="LOG.mcap")
    p.add_argument("--rrd", metavar="OUT.rrd", help="only write the recording (and OUT.rbl beside it); open nothing")
    p.add_argument("--web", action="store_true",
                   help="serve Rerun's web viewer on http://127.0.0.1:PORT instead of opening the native one")
    p.add_argument("--web-port", type=int, default=9090, metavar="PORT", help="the web viewer's port (default 9090)")
    p.set_defaults(func=cmd_view)

    p = sub.add_parser("replay", help="run a logged run again and check it is bit-identical to the log")
    p.add_argument("log", metavar="LOG.mcap")
    p.set_defaults(func=cmd_replay)

    p = sub.add_parser("resume", help="continue an interrupted run from its log, into <log>-resumed.mcap")
    p.add_argument("log", metavar="LOG.mcap")
    p.add_argument("--log", dest="log_dir", metavar="DIR", help="folder of the resumed log (default: the log's)")
    p.set_defaults(func=cmd_resume)


def cmd_inspect(args) -> int:
    from suites.harness.log_mcap import inspect_log

    info = inspect_log(args.log)
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    state = "complete" if info["complete"] else "INCOMPLETE: never closed (killed, or the disk filled); recovered"
    table = Table(title=f"{info['file']}: {info['messages']} messages, t in "
                        f"[{info['time_range_s'][0]:g}, {info['time_range_s'][1]:g}], {state}")
    for col in ("channel", "schema", "messages"):
        table.add_column(col)
    for ch in info["channels"]:
        table.add_row(ch["topic"], ch["schema"], str(ch["messages"]))
    out.print(table)
    run = Table(title="run (geomint.run)")
    run.add_column("key")
    run.add_column("value")
    for key, value in info["run"].items():
        run.add_row(key, value)
    for key, value in (info["metrics"] or {}).items():
        run.add_row(f"metrics.{key}", fmt(value))
    out.print(run)
    return 0


def cmd_replay(args) -> int:
    from suites.harness import runner

    rep = runner.replay_log(args.log)
    verdict = "bit-identical" if rep.identical else "NOT bit-identical"
    out.print(f"{rep.path}: {rep.steps_compared} logged states compared, max |difference| = "
              f"{rep.max_abs_difference:.3e}: {verdict} (logged by {rep.logged_by})")
    return 0 if rep.identical else 1


def cmd_view(args) -> int:
    from suites.harness import viewer

    if args.rrd:
        check_writable("--rrd", args.rrd)
    rrd, rbl = viewer.convert(args.log, args.rrd)
    err.print(f"wrote {rrd} and {rbl}")
    if args.rrd:
        return 0
    if args.web:
        err.print(f"serving the web viewer at http://127.0.0.1:{args.web_port} (Ctrl-C to stop)")
    return viewer.open_viewer(rrd, rbl, args.web_port if args.web else None)


def cmd_resume(args) -> int:
    from suites.harness import runner

    if args.log_dir:
        check_writable("--log", args.log_dir, folder=True)
    with progress_bars() as progress:
        result = runner.resume_log(args.log, args.log_dir, progress=lambda done, total: progress("resume", done, total))
    if result.error:
        err.print(f"[red]the resumed run failed: {result.error}[/red]")
        return 1
    out.print(f"resumed to step {result.steps}: {result.log_path}", soft_wrap=True)
    return 0
