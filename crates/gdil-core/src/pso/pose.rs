//! Waypoint pose optimiser (spec §4.8): filled in once the robot chain lands.
