//! What runs on the robot: force sensing, the hybrid force/position law (SPEC §3), and later
//! the uncalibrated-camera planner (SPEC §4). Built in the simulator/controller issue.
