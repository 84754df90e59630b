"""
Convert a data file into a rosbag2 bag for replay, or a bag into a CSV or MATLAB file.

INPUT is an LVM, TDMS, CSV or MAT file (by extension, or --format): OUT is a new bag
folder (MCAP) with one sensor_msgs/JointState topic per group of the file (default), or
per --topic TOPIC:NAME=CHANNEL[,NAME=CHANNEL...] (NAME= may be left out to keep the
channel's name). Stamps are the file's start time (where it states one) plus the sample
times, in whole nanoseconds; `ros2 bag play` and the replay node play the bag.

INPUT is a bag: OUT ends in .csv (one time [s] column and one TOPIC:NAME column per
signal) or .mat (one struct per topic: topic, names, t, values); --topic TOPIC chooses
topics (default: every topic with numbers).
"""
from __future__ import annotations

import argparse

from sysid.cli._datafile import add_file_arguments, file_options, is_file_input
from sysid.datafiles import read_file
from sysid.datafiles.convert import bag_to_file, file_to_bag, parse_topic_choice
from sysid.timebase import iso_utc, to_seconds

__all__ = ['add_arguments', 'run']


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``sysid convert``."""
    parser.add_argument('input', metavar='INPUT', help='data file, or bag to export')
    parser.add_argument('--out', required=True, metavar='OUT',
                        help='bag folder to create (from a file), or .csv/.mat (from a bag)')
    parser.add_argument('--topic', action='append', default=[], metavar='SPEC',
                        help='file -> bag: TOPIC:NAME=CHANNEL[,...] (repeatable); bag -> '
                             'file: a topic to export (repeatable)')
    parser.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap',
                        help='bag storage (default: %(default)s)')
    add_file_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Convert args.input to args.out and print what was written."""
    if is_file_input(args.input, args):
        data = read_file(args.input, file_options(args))
        counts = file_to_bag(data, args.out, [parse_topic_choice(s) for s in args.topic],
                             args.storage)
        print(f'wrote bag {args.out} ({args.storage}) from {args.input}')
        if data.start_ns is not None:
            print(f'  stamps from {iso_utc(to_seconds(data.start_ns))} ({data.start_note})')
        else:
            print('  stamps = the file\'s times (it states no start time)')
    else:
        counts = bag_to_file(args.input, args.out, args.topic)
        print(f'wrote {args.out} from bag {args.input}')
    for topic, count in counts.items():
        print(f'  {topic}: {count} samples')
    return 0
