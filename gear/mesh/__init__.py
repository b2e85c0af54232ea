"""Part meshes (TSDF fusion of per-part rendered depth)."""
from gear.mesh.tsdf import MeshSettings, fuse_depth, part_meshes

__all__ = ["MeshSettings", "fuse_depth", "part_meshes"]
