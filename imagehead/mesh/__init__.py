"""3D mesh mode: muscle-function visemes, PCA over morph targets, GLB and rendered video."""

from .gltf import read_glb, write_glb
from .meshset import MeshVisemes, load_mesh_visemes, sample_head_path
from .raster import Camera, render_mesh
from .renderer import DEFAULT_MESH_SIZE, MeshRenderer
from .sinks import MESH_SUFFIXES, GlbSink, MeshSequenceSink

__all__ = ["Camera", "DEFAULT_MESH_SIZE", "GlbSink", "MESH_SUFFIXES", "MeshRenderer", "MeshSequenceSink",
           "MeshVisemes", "load_mesh_visemes", "read_glb", "render_mesh", "sample_head_path", "write_glb"]
