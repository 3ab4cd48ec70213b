"""Compatibility shim: the bag layer before its split into modules of one job each.

New code imports from the modules themselves:

* :mod:`eha_ftc_ros.bag.schema`  -- message definitions (``message_definition``, type hashes)
* :mod:`eha_ftc_ros.bag.qos`     -- the ``offered_qos_profiles`` YAML
* :mod:`eha_ftc_ros.bag.writer`  -- :class:`BagWriter`
* :mod:`eha_ftc_ros.bag.reader`  -- :class:`BagReader` and its named records
* :mod:`eha_ftc_ros.bag.recover` -- :func:`recover` and the ``info``/``recover`` command line

This module re-exports the old public names (``copy_bag``, which nothing used, is gone) and
keeps ``python -m eha_ftc_ros.bag.rosbag2_mcap recover SRC DST`` working.
"""

import sys

from .errors import BagError
from .qos import default_qos_profiles, qos_profiles_to_yaml
from .reader import BagMessage, BagReader, DecodedMessage, TimedBagMessage
from .recover import main, recover
from .schema import SEPARATOR, message_definition, parse_msg_dependencies, type_description_hash
from .writer import BagWriter

__all__ = [
    "BagError", "BagMessage", "BagReader", "BagWriter", "DecodedMessage", "SEPARATOR",
    "TimedBagMessage", "default_qos_profiles", "message_definition",
    "parse_msg_dependencies", "qos_profiles_to_yaml", "recover", "type_description_hash",
]

if __name__ == "__main__":
    sys.exit(main())
