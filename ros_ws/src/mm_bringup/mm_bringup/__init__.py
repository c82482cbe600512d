"""mm_bringup."""
