"""ROS 2 messages as the console speaks them (no rclpy: the wire formats themselves).

``types``: the one type store (ROS 2 Humble's, from rosbags) every part encodes with, the
message definitions the recorder and Foxglove publish, CDR in and out. The encodings of
particular messages live beside the part that owns them: joint states with the links
(``links.ros_cdr``), compressed images with the camera (``camera.frames``), the live
topics with Foxglove (``foxglove_live``), rmw_zenoh's type hashes with its link.
"""
