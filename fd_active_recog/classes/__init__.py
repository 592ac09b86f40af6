"""Method C: class recognition from one silhouette with 3D shape priors (paper 002)."""
