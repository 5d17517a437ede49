"""Types and helpers shared by all three packages (pure core: no ROS imports)."""
