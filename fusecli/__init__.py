"""fuse: sensor-fusion log processing (read → calibrate → filter/smooth → write)."""

__version__ = "0.1.0"
