"""Animation: edits that follow a moving mesh, edits keyed over time, camera paths, shots.

- :class:`MeshSequence`: one pose of a mesh per frame (files or arrays), same triangles.
- :class:`CameraPath`: the scene's camera, a turntable, or cameras keyed per frame.
- :class:`Shot`: a Session's scene at any frame (poses, keyed edits, camera), rendered.
"""

from .camera import CameraPath
from .sequence import MeshSequence
from .shot import Shot, frame_seed

__all__ = ["CameraPath", "MeshSequence", "Shot", "frame_seed"]
