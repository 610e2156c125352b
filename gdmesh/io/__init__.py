"""Writers: atomic file output, partition files, meshes."""
