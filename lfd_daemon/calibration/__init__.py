"""Camera calibration from a ChArUco board."""
