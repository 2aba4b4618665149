"""Studies beyond one sweep: the s5.5 failsafe limits, the linearised stability map, the report builder."""
