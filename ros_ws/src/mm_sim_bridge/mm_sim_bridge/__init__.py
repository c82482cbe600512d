"""mm_sim_bridge."""
