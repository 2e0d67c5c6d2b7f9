"""The synthetic stereo renderer: scenes, meshes, water, light, imaging, truth; its sources."""
