"""Mesh and point-cloud geometry shared by datasets, manuals and physics."""
