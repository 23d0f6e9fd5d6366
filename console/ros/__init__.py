"""ROS 2 messages as the console speaks them (no rclpy: the wire formats themselves).

``types``: the one type store (ROS 2 Humble's, from rosbags) every part encodes with, the
message definitions the recorder and Foxglove publish, CDR in and out. ``joint_states``:
JointState's bytes and the checks on what comes in; ``commands``: how each ROS 2
controller takes joint commands. The encodings of other messages live beside the part that
owns them: compressed images with the camera (``camera.frames``), the live
topics with Foxglove (``foxglove_live``), rmw_zenoh's type hashes with its link.
"""
