"""The tracking and geometry server: tracker client, mapping, 4D core, scene, broadcast."""
