"""Frames and rotations, cameras (camera_info, distortion) and view spheres: shared by every cue."""
