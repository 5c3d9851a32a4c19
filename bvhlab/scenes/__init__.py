"""Named scenes: procedural meshes, instanced worlds, shaded scenes and hard cases."""
