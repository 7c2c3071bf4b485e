"""The shipped scenarios, wings, tables and kinematics, as package data (``flapfsi.scenarios``):
an installed flapfsi finds them here as a source checkout finds its ``scenarios/`` folder."""
