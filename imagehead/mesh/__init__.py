"""3D mesh mode: muscle-function visemes, PCA over morph targets, GLB and rendered video."""

from .gltf import read_glb, write_glb
from .meshset import MeshVisemes, load_mesh_visemes, sample_head_path
from .pipeline import synthesize_mesh
from .raster import Camera, render_mesh

__all__ = ["Camera", "MeshVisemes", "load_mesh_visemes", "read_glb", "render_mesh", "sample_head_path",
           "synthesize_mesh", "write_glb"]
