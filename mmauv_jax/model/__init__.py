"""Physics of the plant only: kinematics and the 9-DOF momentum model (thesis ch. 2). Imports no control."""
