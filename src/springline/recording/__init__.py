"""Recordings: a robot's zenoh keys into MCAP files with ROS 2 schemas, and back for replay."""
