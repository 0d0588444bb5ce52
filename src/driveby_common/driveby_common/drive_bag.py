"""
Front door of the drive bag I/O under its first import path.

``from driveby_common import drive_bag`` keeps working for every caller: the names live in
:mod:`driveby_common.bag` (topics, CDR codec, reader, writer, recovery) and are imported
here, with the bag errors of :mod:`driveby_common.errors`. The ``_IMU_ACC``, ``_ODOM_POS``
and ``_ODOM_VEL`` aliases name the public ``IMU_ACCEL_X_COLUMN``, ``ODOM_CHAINAGE_COLUMN``
and ``ODOM_SPEED_COLUMN`` for code written against the first module.
"""
from driveby_common.bag import *  # noqa: F401,F403 - the front door re-exports the package
from driveby_common.bag import __all__ as _bag_all
from driveby_common.bag.cdr import IMU_ACCEL_X_COLUMN as _IMU_ACC  # noqa: F401
from driveby_common.bag.cdr import ODOM_CHAINAGE_COLUMN as _ODOM_POS  # noqa: F401
from driveby_common.bag.cdr import ODOM_SPEED_COLUMN as _ODOM_VEL  # noqa: F401
from driveby_common.errors import (BagNotFoundError, CorruptBagError,  # noqa: F401
                                   DriveBagError, EmptyBagError, MessageTypeError,
                                   MissingTopicError, NoOdometryError)

__all__ = sorted([*_bag_all, 'BagNotFoundError', 'CorruptBagError', 'DriveBagError',
                  'EmptyBagError', 'MessageTypeError', 'MissingTopicError',
                  'NoOdometryError'])
