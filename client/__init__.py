"""The thin stereo renderer: knows 3D meshes, cameras and walls, nothing of 4D."""
