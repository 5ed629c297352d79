"""`tmaze bag recover BAG`: finish the .mcap files a killed recorder left unfinished."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    b = sub.add_parser(
        "bag",
        help="bag tools: recover a bag whose recorder was killed",
        description="Tools for rosbag2 MCAP bags (recorded by recorder_node or tmaze demo).",
    )
    tools = b.add_subparsers(dest="tool", required=True, metavar="TOOL")
    r = tools.add_parser(
        "recover",
        help="rewrite unfinished .mcap files into finished ones every reader opens",
        description="A recorder killed with SIGKILL leaves its last .mcap file without summary "
        "and footer: our reader reads it, rosbags, mcap and Foxglove refuse it. recover "
        "rewrites each such file in place, keeping every whole chunk (the writer flushes "
        "every 0.5 s, so at most about a second is lost), and metadata.yaml to match. "
        "Finished files are kept as they are. A bag still being recorded, or a file that is not "
        "an MCAP file, is refused with every file left as it is.",
    )
    r.add_argument("bags", nargs="+", metavar="BAG", help="bag directory or .mcap file")
    r.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tmaze_analysis.bag import recover_bag

    for bag in args.bags:
        for f in recover_bag(bag):
            if f.empty:
                print(
                    f"{f.file}: holds nothing (cut before the end of its header); left as it "
                    "is, and out of metadata.yaml"
                )
            elif f.recovered:
                print(
                    f"{f.file}: recovered {f.messages} messages (dropped the last "
                    f"{f.lost_bytes} bytes, an unfinished chunk)"
                )
            else:
                print(f"{f.file}: finished already ({f.messages} messages), kept")
    return 0
