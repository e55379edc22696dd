"""File formats: one owner for each (BVH, the run folder, exports)."""
