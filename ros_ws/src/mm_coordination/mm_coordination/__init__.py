"""mm_coordination."""
