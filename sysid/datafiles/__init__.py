"""
Data from outside ROS: LabVIEW LVM and TDMS, CSV and MATLAB files as sysid signals.

Each format has a reader module (:mod:`~sysid.datafiles.lvm`, :mod:`~sysid.datafiles.tdms`,
:mod:`~sysid.datafiles.csvfile`, :mod:`~sysid.datafiles.matfile`) that returns a
:class:`DataFile` of named channels with times in seconds; :data:`FORMATS` picks the
reader by extension or ``--format`` and checks the content; :func:`read_file_signal`
gives channels as the :class:`sysid.bag.Signal` that bags give, so ``align_io`` and the
fits take files unchanged. :mod:`~sysid.datafiles.convert` writes files into rosbag2
bags and bags into CSV or MAT files.
"""
from typing import TYPE_CHECKING

from sysid._lazy import lazy_getattr

if TYPE_CHECKING:
    from sysid.datafiles.channels import (
        Channel,
        ChannelInfo,
        DataFile,
        FileInfo,
        ReadOptions,
        to_signal,
    )
    from sysid.datafiles.formats import (
        file_info,
        Format,
        FORMATS,
        is_data_file,
        read_file,
        read_file_signal,
        sniff,
    )

# Loaded on first use (sysid._lazy): importing one subpackage does not import all.
_EXPORTS = {
    'Channel': 'sysid.datafiles.channels',
    'ChannelInfo': 'sysid.datafiles.channels',
    'DataFile': 'sysid.datafiles.channels',
    'file_info': 'sysid.datafiles.formats',
    'FileInfo': 'sysid.datafiles.channels',
    'Format': 'sysid.datafiles.formats',
    'FORMATS': 'sysid.datafiles.formats',
    'is_data_file': 'sysid.datafiles.formats',
    'read_file': 'sysid.datafiles.formats',
    'read_file_signal': 'sysid.datafiles.formats',
    'ReadOptions': 'sysid.datafiles.channels',
    'sniff': 'sysid.datafiles.formats',
    'to_signal': 'sysid.datafiles.channels',
}
__getattr__ = lazy_getattr(__name__, _EXPORTS, globals())

__all__ = [
    'FORMATS',
    'Channel',
    'ChannelInfo',
    'DataFile',
    'FileInfo',
    'Format',
    'ReadOptions',
    'file_info',
    'is_data_file',
    'read_file',
    'read_file_signal',
    'sniff',
    'to_signal',
]
