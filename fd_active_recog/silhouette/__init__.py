"""The silhouette cue (method A.1-A.2): segmentation, Fourier descriptors, the view-sphere database,
matching, single-view recognition, verification and pose refinement."""
