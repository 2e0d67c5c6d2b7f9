"""Per-image stages: grey-world colour restoration, HSV ROI, arm mask, the 2D detector."""
