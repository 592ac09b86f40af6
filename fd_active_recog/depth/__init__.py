"""Depth cue (method B): point clouds of depth views, surface-normal descriptors, distances, ICP."""
