"""Mission definition and the STAT planner: occupancy grid, A*, cost fields, assignment,
waypoints and replan triggers. Pure: arrays in, arrays (or frozen dataclasses) out."""
