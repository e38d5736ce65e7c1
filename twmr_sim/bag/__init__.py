# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""rosbag2-format (MCAP storage) bags without rosbag2: reader, writer, recorder, player.

Modules:
    reader: ``BagReader``: a bag directory or lone ``.mcap`` file, messages in time order.
    mcap_reader: one ``.mcap`` file read through its summary, or recovered after a cut.
    message_types: type names normalised, the installed Python message classes.
    writer: ``BagWriter`` and ``WriterOptions``: write a bag (metadata version 9, MCAP).
    mcap_writer: one ``.mcap`` file being written, its chunks flushed by size and age.
    metadata: a bag directory's ``metadata.yaml``, loaded or written whole.
    qos: offered QoS as bags record it, the QoS a recorder requests.
    message_definitions: a type's ``ros2msg`` definition and ``RIHS01`` hash (schemas).
    recorder: the recorder node's parameters (``SCHEMA``) and default topics.
    player: playback options, timing schedule, QoS choice and the player node's ``SCHEMA``.
    recorder_node: ``RecorderNode``, the rclpy node that records topics into a ``BagWriter``.
    player_node: ``PlayerNode`` and ``play_bag``, which publish a bag with its original timing.

Only the two ``*_node`` modules import rclpy; ``twmr_sim.cli.bag`` holds ``twmr record`` and
``twmr play``.
"""
