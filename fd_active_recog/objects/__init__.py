"""The known objects: meshes and primitives, their silhouettes and shaded images, test scenes."""
