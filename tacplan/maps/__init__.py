"""The world model built from touch: grid geometry, log-odds occupancy, the decaying tactile
memory (paper §4.3), terrain proxies (§4.2), tentacle kinematics, footprint collision, and
contact maps on disk (native .npz and ROS map_server)."""
