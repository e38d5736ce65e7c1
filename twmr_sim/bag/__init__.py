# Copyright 2026 twmr developers
# Licensed under the Apache License, Version 2.0 (see LICENSE).
"""rosbag2 bags (MCAP or sqlite3 storage) and ROS 1 bags without rosbag2: read, write, play.

Modules:
    reader: ``BagReader``: a bag directory or lone file, messages in time order.
    storage: what each storage file reader gives ``BagReader`` (``BagMessage``, skipped records).
    mcap_reader: one ``.mcap`` file read through its summary, or scanned and recovered.
    mcap_records: MCAP records (chunks, messages, summary records) decoded with every length
        checked.
    metadata_fields: what ``metadata.yaml`` says, field by field, checked for the reader.
    sqlite3_reader: one ``.db3`` file, read through rosbags.
    ros1_reader: one ROS 1 ``.bag`` file, read through rosbags, messages converted to CDR.
    message_types: type names, deserialisation through rosbags' type store, installed classes.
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
