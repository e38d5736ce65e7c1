# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""rosbag2-format (MCAP storage) bags without rosbag2: reader, recorder, player.

Modules:
    reader: ``BagReader``: a bag directory or lone ``.mcap`` file, messages in time order.
    mcap_reader: one ``.mcap`` file read through its summary or recovered after a cut.
    message_types: type names normalised, their installed Python classes.
    writer: ``BagWriter`` and ``WriterOptions``: write a bag (metadata version 9, MCAP storage).
    mcap_writer: one ``.mcap`` file being written, flushed by chunk size and age.
    metadata: load and write a bag directory's ``metadata.yaml``.
    qos: offered QoS as bags record it, the QoS a recorder requests.
    message_definitions: a type's ``ros2msg`` definition and ``RIHS01`` hash for the schemas.
    recorder_node: ``RecorderNode``, the rclpy node that records topics into a ``BagWriter``.
    player: playback timing and QoS choices (no rclpy).
    player_node: ``PlayerNode`` and ``play_bag``, which publish a bag with its original timing.
    cli: the ``twmr record`` and ``twmr play`` sub-commands.

Importing this package imports nothing from ROS.
"""


def one_line(exc: BaseException) -> str:
    """Return an exception's message on one line (rclpy's name errors span three)."""
    return ' '.join(line.strip() for line in str(exc).splitlines()[:2] if line.strip())
