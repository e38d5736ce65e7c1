# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""``twmr record`` and ``twmr play``: the rosbag2-format recorder and player from the shell.

Bad input (a missing or damaged bag, an option out of range) raises ``BagError`` or
``ParameterError``, which ``twmr_sim.cli.main`` reports in one line with exit code 2. ROS is
imported only once the arguments and the bag have been checked.
"""
from __future__ import annotations

import argparse
from pathlib import Path
import signal
import sys
from typing import Any

# Same values as twmr_sim.bag.player.DEFAULT_CLOCK_HZ and PlayOptions.wait_for_all_acked,
# kept here so that building the parser imports nothing heavy.
_DEFAULT_CLOCK_HZ = 40.0
_DEFAULT_ACK_WAIT_S = 30.0


def register(subparsers: Any) -> None:
    """Add the ``record`` and ``play`` sub-commands."""
    record = subparsers.add_parser(
        'record', help='record topics into a rosbag2 bag (MCAP)',
        description='Record topics into a rosbag2 bag directory (metadata version 9, MCAP '
                    'storage) until Ctrl-C or --duration. Without --topics or --all, records '
                    'the default twmr topics.')
    which = record.add_mutually_exclusive_group()
    which.add_argument('--topics', nargs='+', metavar='TOPIC',
                       help='topics to record (relative names resolve in the root namespace)')
    which.add_argument('--all', action='store_true', dest='all_topics',
                       help='record every topic with a publisher, also those appearing later')
    record.add_argument('--out', '-o', type=Path, default=None, metavar='DIR',
                        help='bag directory to create (default: rosbag2_<date>-<time>)')
    record.add_argument('--duration', type=float, default=None, metavar='S',
                        help='stop after S seconds of wall time')
    record.add_argument('--use-sim-time', action='store_true',
                        help='stamp messages with /clock time')
    record.add_argument('--max-bag-size', type=int, default=0, metavar='BYTES',
                        help='split into a new .mcap file at this size (0: never)')
    record.add_argument('--max-bag-duration', type=float, default=0.0, metavar='S',
                        help='split into a new .mcap file after S seconds of messages (0: never)')
    record.add_argument('--flush-period', type=float, default=1.0, metavar='S',
                        help='longest time a received message stays unwritten (default 1.0)')
    record.add_argument('--chunk-size', type=int, default=256 * 1024, metavar='BYTES',
                        help='write a chunk at this size (default 262144)')
    record.set_defaults(handler=_record)

    play = subparsers.add_parser(
        'play', help='play a bag (rosbag2 MCAP or sqlite3, ROS 1) with its original timing',
        description='Publish the messages of a bag on their topics with their original '
                    'timing: a rosbag2 bag directory (MCAP or sqlite3 storage), or an .mcap, '
                    '.db3 or ROS 1 .bag file (its messages converted to CDR).')
    play.add_argument('bag', type=Path, metavar='BAG',
                      help='bag directory, or .mcap, .db3 or ROS 1 .bag file')
    play.add_argument('--rate', type=float, default=1.0, metavar='R',
                      help='speed factor (2.0: twice as fast)')
    play.add_argument('--loop', action='store_true', help='play again until Ctrl-C')
    play.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                      help='skip the first S seconds of the bag')
    play.add_argument('--topics', nargs='+', metavar='TOPIC', default=(),
                      help='play only these topics')
    play.add_argument('--remap', nargs='+', metavar='OLD:=NEW', default=(),
                      help='publish topic OLD as NEW')
    play.add_argument('--clock', nargs='?', type=float, const=_DEFAULT_CLOCK_HZ, default=0.0,
                      metavar='HZ', help=f'publish /clock from the bag time at HZ (default '
                                         f'{_DEFAULT_CLOCK_HZ:g}) and at each message')
    play.add_argument('--wait-for-subscribers', type=int, default=0, metavar='N',
                      help='before playing, wait for N subscribers on every topic')
    play.add_argument('--wait-timeout', type=float, default=5.0, metavar='S',
                      help='longest wait for subscribers (default 5)')
    play.add_argument('--wait-for-all-acked', type=float, default=_DEFAULT_ACK_WAIT_S,
                      metavar='S',
                      help='after the last message wait up to S seconds until every '
                           'subscriber of a reliable topic acknowledged all of it, and drop '
                           'a message the subscribers held back for S (default %(default)g; '
                           '0: do not wait)')
    play.set_defaults(handler=_play)


def _record(args: argparse.Namespace) -> int:
    from twmr_control.core.validation import positive
    from twmr_sim.bag.reader import BagReader
    from twmr_sim.bag.writer import WriterOptions
    from twmr_sim.errors import BagError

    options = WriterOptions(chunk_size=args.chunk_size, flush_period=args.flush_period,
                            max_bag_size=args.max_bag_size,
                            max_bag_duration=args.max_bag_duration)
    if args.duration is not None:
        positive('--duration', args.duration)
    if args.out is not None and args.out.exists():
        raise BagError(f'{args.out}: exists already (a recording never overwrites a bag)')

    from twmr_sim.bag.recorder_node import run_recorder

    ros_args = ['--ros-args', '-p', 'use_sim_time:=true'] if args.use_sim_time else []
    holder: dict[str, Path] = {}

    def keep_path(node: Any) -> None:
        holder['path'] = node.bag_path

    run_recorder(args=ros_args, duration=args.duration, topics=args.topics,
                 all_topics=args.all_topics, output=args.out, writer_options=options,
                 on_start=keep_path)
    path = holder.get('path')
    if path is not None and path.exists():
        bag = BagReader(path, allow_empty=True)
        counts = ', '.join(f'{t.name} {t.message_count}' for t in bag.topics.values())
        print(f'recorded {bag.message_count} messages to {path} ({counts or "no topics"})')
    return 0



def _play(args: argparse.Namespace) -> int:
    from twmr_sim.bag.player import PlayOptions
    from twmr_sim.bag.reader import BagReader
    from twmr_sim.errors import BagError

    options = PlayOptions(rate=args.rate, loop=args.loop, start_offset=args.start_offset,
                          topics=tuple(args.topics or ()), remap=tuple(args.remap or ()),
                          clock_hz=args.clock or 0.0,
                          wait_for_subscribers=args.wait_for_subscribers,
                          wait_timeout=args.wait_timeout,
                          wait_for_all_acked=args.wait_for_all_acked)
    reader = BagReader(args.bag)
    if options.topics:
        reader.require_topics(options.topics)

    from twmr_control.ros.node import StopFlag
    from twmr_sim.bag.player_node import play_bag

    stop = StopFlag()
    previous = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        stats = play_bag(reader, options, stop=stop, freeze_gc=True)
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    if stats.message_count == 0 and reader.skipped_records and not stats.stopped:
        raise BagError(f'{reader.path}: nothing left to play ({reader.warning})')
    skipped = ''.join(f'; skipped {topic} ({kind} not installed)'
                      for topic, kind in stats.skipped.items())
    print(f'played {stats.message_count} messages on {len(stats.published)} topics in '
          f'{stats.wall_time_s:.3f} s ({stats.loops} pass{"es" if stats.loops != 1 else ""})'
          f'{skipped}', file=sys.stdout)
    if reader.warning:
        print(f'twmr play: warning: {reader.warning}', file=sys.stderr)
    if stats.dropped:
        counts = ', '.join(f'{count} on {topic}' for topic, count in stats.dropped.items())
        print(f'twmr play: warning: dropped {counts}: the history stayed full (a subscriber '
              f'acknowledged nothing) for {options.wait_for_all_acked:g} s '
              '(--wait-for-all-acked)', file=sys.stderr)
    if stats.unacked_topics:
        print(f'twmr play: warning: {stats.unacked_topics} reliable topic(s) not acknowledged by '
              f'every subscriber {options.wait_for_all_acked:g} s after the last message; '
              'a subscriber may miss their last messages (--wait-for-all-acked)',
              file=sys.stderr)
    return 0
